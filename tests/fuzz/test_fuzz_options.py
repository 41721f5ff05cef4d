"""Fuzz every numeric option of every command (found by walking the CLI, so a new one is fuzzed or
the coverage test fails): NaN, infinities, huge and tiny numbers, zero, negatives, integers beyond
64 bits and text that is no number. Every run must keep the bad-input guarantees (harness.check)."""

from __future__ import annotations

import typing

import pytest
import typer
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz.conftest import fuzz_settings
from tests.fuzz.harness import check, scratch
from tests.fuzz.mutations import EXTREMES


def base(command: str, c, d) -> list:
    """A run of ``command`` that succeeds with the defaults (reading the corpus ``c``, writing into
    ``d``); the fuzzed option is added to it. Kept small: a few hundred of them run in CI."""
    return {
        "plan": ["plan", c.path, "-o", d / "t.mcap", "--no-tf", "--json"],
        "plan-iterative": ["plan", c.path, "-m", "iterative", "-o", d / "t.mcap", "--no-tf", "--json"],
        "plan-correct": ["plan", c.path, "--correct", c.measurement, "-o", d / "t.mcap", "--no-tf", "--json"],
        "simulate": ["simulate", c.trial, "-o", d / "s.mcap", "--json"],
        "stream": ["stream", c.trial, "--dry-run", "-o", d / "log.mcap", "--json"],
        "evaluate": ["evaluate", c.measurement, "--trial", c.trial, "--json", "--csv", d / "e.csv"],
        "measure import": ["measure", "import", c.export_notime, "--trial", c.trial, "-o", d / "r.mcap"],
        "measure simulate": ["measure", "simulate", c.simulation, "-o", d / "r.mcap", "--seed", "1"],
        "plant random": ["plant", "random", "-o", d / "p.yaml", "--seed", "1"],
        "calibrate plan": ["calibrate", "plan", "-o", d / "c.mcap", "--poses", "2", "--json"],
        "log decode": ["log", "decode", c.stream, "--format", "json"],
    }[command]


#: every numeric option: (command, option, the base run it is added to)
OPTIONS = [
    ("plan", "--tolerance", "plan-iterative"), ("plan", "--control-period", "plan"), ("plan", "--v-max", "plan"),
    ("plan", "--a-max", "plan"), ("plan", "--j-max", "plan"), ("plan", "--tf-rate", "plan"),
    ("plan", "--gain", "plan-correct"),
    ("simulate", "--rate-ms", "simulate"), ("simulate", "--record-ms", "simulate"), ("simulate", "--extras-ms", "simulate"),
    ("stream", "--bitrate", "stream"), ("stream", "--bus-budget", "stream"), ("stream", "--start-tolerance", "stream"),
    ("evaluate", "--time-offset", "evaluate"),
    ("measure import", "--rate", "measure import"), ("measure import", "--time-offset", "measure import"),
    ("measure simulate", "--seed", "measure simulate"), ("measure simulate", "--frame-seed", "measure simulate"),
    ("measure simulate", "--rate", "measure simulate"), ("measure simulate", "--noise-um", "measure simulate"),
    ("measure simulate", "--noise-um-per-m", "measure simulate"), ("measure simulate", "--scatter", "measure simulate"),
    ("measure simulate", "--bias", "measure simulate"), ("measure simulate", "--pre", "measure simulate"),
    ("measure simulate", "--post", "measure simulate"),
    ("plant random", "--seed", "plant random"),
    ("calibrate plan", "--poses", "calibrate plan"), ("calibrate plan", "--hold", "calibrate plan"),
    ("calibrate plan", "--seed", "calibrate plan"), ("calibrate plan", "--v-max", "calibrate plan"),
    ("calibrate plan", "--a-max", "calibrate plan"), ("calibrate plan", "--j-max", "calibrate plan"),
    ("calibrate plan", "--approach-deg", "calibrate plan"),
    ("log decode", "--node", "log decode"),
]
#: numeric options not fuzzed, and why
NOT_FUZZED = {
    ("emulate", "--bitrate"): "snake emulate serves drives until it is stopped (its bitrate check is the stream's: "
                              "MIN_BITRATE..MAX_BITRATE, tests/hardware)",
}
#: slow runs whose options are fuzzed with fewer examples (a valid value runs the whole command)
SLOW = {"stream", "plan-correct", "calibrate plan"}


def _numeric(p) -> bool:
    """Whether the click parameter ``p`` takes an int or a float (typer ≥ 0.29 keeps the annotation,
    earlier ones only the click type)."""
    td = getattr(p, "type_descriptor", None)
    if td is not None:
        ann = td.annotation
        return bool((set(typing.get_args(ann)) or {ann}) & {int, float})
    return type(p.type).__name__ in {"IntParamType", "FloatParamType", "IntRange", "FloatRange"}


def numeric_options() -> set[tuple[str, str]]:
    """(command, option) of every int or float option of the CLI."""
    from snakecli.cli.app import app

    found = set()

    def walk(cmd, path):
        for name, sub in getattr(cmd, "commands", {}).items():
            walk(sub, path + [name])
        for p in getattr(cmd, "params", ()) if not hasattr(cmd, "commands") else ():
            if _numeric(p) and p.opts[0].startswith("-"):
                found.add((" ".join(path), max(p.opts, key=len)))

    walk(typer.main.get_command(app), [])
    return found


def test_every_numeric_option_is_fuzzed():
    opts = numeric_options()
    assert ("plan", "--v-max") in opts and ("simulate", "--rate-ms") in opts
    fuzzed = {(c, o) for c, o, _b in OPTIONS}
    assert not fuzzed & set(NOT_FUZZED)
    assert fuzzed | set(NOT_FUZZED) == opts


VALUES = st.one_of(
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=-1e-3, max_value=1e-3).map(repr),
    st.integers(-(1 << 70), 1 << 70).map(str),
    st.integers(-3, 300).map(str),
)


def _fuzz(corpus, option_index: int, value: str, second) -> None:
    command, opt, b = OPTIONS[option_index % len(OPTIONS)]
    with scratch() as d:
        args = base(b, corpus, d) + [opt, value]
        if second is not None:  # a second option of the same command at once
            same = [o for c, o, bb in OPTIONS if bb == b and o != opt]
            if same:
                args += [same[second[0] % len(same)], second[1]]
        check(args, d, record=d / "log.mcap" if command == "stream" else None)


FAST = [i for i, (_c, _o, b) in enumerate(OPTIONS) if b not in SLOW]
SLOW_I = [i for i, (_c, _o, b) in enumerate(OPTIONS) if b in SLOW]


@fuzz_settings(60)
@given(i=st.sampled_from(FAST), value=VALUES, second=st.none() | st.tuples(st.integers(0, 20), VALUES))
def test_numeric_options(corpus, i, value, second):
    _fuzz(corpus, i, value, second)


@fuzz_settings(12)
@given(i=st.sampled_from(SLOW_I), value=VALUES)
def test_numeric_options_of_slow_commands(corpus, i, value):
    _fuzz(corpus, i, value, None)


@pytest.mark.parametrize("command, opt, b", OPTIONS, ids=[f"{c} {o}" for c, o, _b in OPTIONS])
@pytest.mark.parametrize("value", ["nan", "-inf", "1e999"])
def test_non_finite_is_a_usage_error(corpus, tmp_path, command, opt, b, value):
    """NaN and infinities (1e999 reads as one) are refused by every float option as usage (exit 2);
    an integer option refuses the text as not an integer (exit 2 too)."""
    r = check(base(b, corpus, tmp_path) + [opt, value], tmp_path, record=tmp_path / "log.mcap" if command == "stream" else None)
    assert r.code == 2, r.err
