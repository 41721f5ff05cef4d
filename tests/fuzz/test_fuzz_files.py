"""Fuzz every reader through the CLI: paths, profiles, plant files, tracker exports, and trial,
simulation and measurement files, each mutated (cut at random offsets, bits flipped, numbers made
extreme, NaN/inf, BOM, CRLF, non-UTF-8 bytes, deep and aliased YAML, lines dropped, doubled and
swapped, files of another kind). Every run must keep the bad-input guarantees (harness.check)."""

from __future__ import annotations

import json

from hypothesis import given
from hypothesis import strategies as st

from tests.crafted import rewrite
from tests.fuzz.conftest import fuzz_settings
from tests.fuzz.harness import check, scratch
from tests.fuzz.mutations import JSON_VALUES, apply, binary_steps, text_steps, yaml_steps

KINDS = ["path", "profile", "plant", "trial", "simulation", "measurement", "export", "sa_export", "stream"]


def other_kind(corpus, steps_of_kind):
    """Steps that start from another kind's file (or an empty one)."""
    return st.tuples(st.sampled_from(KINDS + ["empty"]), steps_of_kind)


def _seed(corpus, kind: str) -> bytes:
    return b"" if kind == "empty" else corpus.bytes_of()[kind]


@fuzz_settings(30)
@given(steps=text_steps(), start=st.sampled_from(["path"] * 8 + ["profile", "export", "empty"]))
def test_path_files(corpus, steps, start):
    with scratch() as d:
        p = d / "p.csv"
        p.write_bytes(apply(_seed(corpus, start), steps))
        check(["plan", p, "-o", d / "t.mcap", "--no-tf", "--json"], d)


@fuzz_settings(30)
@given(steps=yaml_steps(), start=st.sampled_from(["profile"] * 8 + ["plant", "path", "empty"]))
def test_profiles(corpus, steps, start):
    with scratch() as d:
        p = d / "p.yaml"
        p.write_bytes(apply(_seed(corpus, start), steps))
        check(["plan", corpus.path, "-p", p, "-o", d / "t.mcap", "--no-tf", "--json"], d)


@fuzz_settings(20)
@given(steps=yaml_steps(), start=st.sampled_from(["plant"] * 8 + ["profile", "empty"]))
def test_plant_files(corpus, steps, start):
    with scratch() as d:
        p = d / "plant.yaml"
        p.write_bytes(apply(_seed(corpus, start), steps))
        check(["simulate", corpus.trial, "--plant", p, "-o", d / "s.mcap", "--rate-ms", "50", "--record-ms", "50",
               "--extras-ms", "0", "--json"], d)


@fuzz_settings(30)
@given(steps=text_steps(), start=st.sampled_from(["export"] * 4 + ["sa_export"] * 3 + ["path", "measurement", "empty"]),
       notime=st.booleans())
def test_tracker_exports(corpus, steps, start, notime):
    with scratch() as d:
        seed = corpus.export_notime.read_bytes() if notime and start == "export" else _seed(corpus, start)
        p = d / "x.csv"
        p.write_bytes(apply(seed, steps))
        check(["measure", "import", p, "--trial", corpus.trial, "-o", d / "r.mcap"], d)


def _command_for(kind: str, f, corpus, d):
    """The command that reads a file of ``kind`` (the file given as ``f``), writing into ``d``."""
    if kind == "trial":
        return ["simulate", f, "-o", d / "s.mcap", "--rate-ms", "5", "--json"]
    if kind == "simulation":
        return ["measure", "simulate", f, "-o", d / "r.mcap", "--seed", "2"]
    if kind == "stream":
        return ["log", "decode", f, "--format", "json"]
    return ["evaluate", f, "--trial", corpus.trial, "--json", "--csv", d / "e.csv"]


@fuzz_settings(40)
@given(kind=st.sampled_from(["trial", "simulation", "measurement", "stream"]), steps=binary_steps(),
       start=st.sampled_from(["same"] * 6 + KINDS + ["empty"]))
def test_mcap_bytes(corpus, kind, steps, start):
    """Cut, flipped, padded files of every MCAP kind, and files of another kind in their place."""
    with scratch() as d:
        seed = _seed(corpus, kind) if start == "same" else _seed(corpus, start)
        f = d / "in.mcap"
        f.write_bytes(apply(seed, steps) if start == "same" else seed)
        check(_command_for(kind, f, corpus, d), d)


def _topics(path) -> list[str]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return sorted(c.topic for c in make_reader(fh).get_summary().channels.values())


def _message_edit(topic: str, index: int, field_pick: int, value: bytes | None):
    """An edit of message ``index`` of ``topic``: one field replaced by the raw JSON ``value`` (NaN
    and Infinity too), or removed (None); ``field_pick`` < 0: the whole message replaced (or dropped)."""
    seen = [0]

    def edit(tp: str, data: bytes):
        if tp != topic:
            return data
        seen[0] += 1
        if seen[0] - 1 != index:
            return data
        if field_pick < 0:
            return value
        d = json.loads(data)
        if not isinstance(d, dict) or not d:
            return data
        key = sorted(d)[field_pick % len(d)]
        if value is None:
            del d[key]
            return json.dumps(d).encode()
        return json.dumps({k: ("@@" if k == key else v) for k, v in d.items()}).encode().replace(b'"@@"', value)

    return edit


@fuzz_settings(25)
@given(kind=st.sampled_from(["trial", "simulation", "measurement"]), topic_pick=st.integers(0, 40),
       index=st.integers(0, 30), field_pick=st.integers(-1, 20), value=st.one_of(st.none(), st.sampled_from(JSON_VALUES)),
       meta=st.one_of(st.none(), st.tuples(st.sampled_from(["kind", "format", "trial_id", "control_period_s", "method",
                                                             "limits", "rate_hz", "waypoints", "info", "lead_in"]),
                                            st.sampled_from(["", "NaN", "1e300", "-1", "plan", "simulation", "[]",
                                                             "{}", "null", "snake/2", "\x00"]))),
       attachment=st.one_of(st.none(), st.tuples(st.sampled_from(["profile.yaml", "path.csv"]), text_steps(),
                                                 st.booleans())))
def test_mcap_contents(corpus, kind, topic_pick, index, field_pick, value, meta, attachment):
    """Well-formed MCAP files with wrong contents: a message field replaced (null, lists of the
    wrong shape, NaN, 1e300, strings) or removed, a whole message replaced, a metadata value
    changed, an attachment mutated (with its SHA-256 record brought up to date, or not)."""
    with scratch() as d:
        src = getattr(corpus, kind)
        atts, rehash = {}, False
        if attachment is not None and kind != "measurement":
            name, steps, rehash = attachment
            from mcap.reader import make_reader

            with open(src, "rb") as fh:
                orig = {a.name: a.data for a in make_reader(fh).iter_attachments()}
            if name in orig:
                atts[name] = apply(orig[name], steps)
        f = rewrite(src, d / "in.mcap", attachments=atts, rehash=rehash,
                    message=_message_edit(_topics(src)[topic_pick % len(_topics(src))], index, field_pick, value),
                    snake_meta=None if meta is None else {meta[0]: meta[1]})
        check(_command_for(kind, f, corpus, d), d)


#: a frame file (evaluate --frame): the identity, which the fuzz mutates
FRAME = b"robot_from_tracker:\n  rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n  translation_mm: [0.5, -2, 3]\n"


@fuzz_settings(30)
@given(steps=yaml_steps(), start=st.sampled_from(["frame"] * 8 + ["profile", "plant", "empty"]))
def test_frame_files(corpus, steps, start):
    with scratch() as d:
        p = d / "frame.yaml"
        p.write_bytes(apply(FRAME if start == "frame" else _seed(corpus, start), steps))
        check(["evaluate", corpus.measurement, "--trial", corpus.trial, "--frame", p, "--json", "--csv", d / "e.csv"], d)
