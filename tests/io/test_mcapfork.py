"""Topics encoded by a forked child process (``TrialWriter.fork``, :mod:`snakecli.io.mcapfork`): the
file holds what one process writes (read by the ``mcap`` library), errors on either side are the
caller's and leave nothing behind."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from mcap.reader import make_reader

from snakecli.core.two_level import plan_two_level
from snakecli.io import mcapfork, trial
from snakecli.io.mcapfile import TrialWriter
from snakecli.io.profile import with_limits
from snakecli.io.trial import read_plan, write_plan

PATH_TEXT = "x,y,z\n10,0,1230\n20,0,1230\n20,10,1230\n"

pytestmark = pytest.mark.skipif(not mcapfork.available(), reason="no fork here: one process writes every topic")


@pytest.fixture(scope="module")
def long_plan(profile, small_path):
    """A plan of several writer blocks (T = 5 ms: ~2,500 samples), so each process writes many chunks."""
    prof = with_limits(profile, control_period=0.005)
    plan = plan_two_level(prof.robot, small_path)
    assert plan.samples > 2 * trial.BLOCK
    return plan, prof


def _content(path):
    """Everything a reader sees, by the mcap library: per topic (schema, log time, publish time,
    sequence, bytes) in the order written, metadata (without the creation time), attachments, statistics."""
    with open(path, "rb") as fh:
        r = make_reader(fh)
        msgs: dict[str, list] = {}
        for schema, channel, m in r.iter_messages(log_time_order=False):
            msgs.setdefault(channel.topic, []).append((schema.name, schema.data, m.log_time, m.publish_time,
                                                       m.sequence, m.data))
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        meta["snake"].pop("created")
        atts = {a.name: (a.media_type, a.data) for a in r.iter_attachments()}
        st = r.get_summary().statistics
    for topic in msgs:
        msgs[topic].sort(key=lambda x: x[4])
    return msgs, meta, atts, (st.message_count, st.message_start_time, st.message_end_time, st.channel_count,
                              st.chunk_count, dict(sorted(st.channel_message_counts.items())))


def _forks(monkeypatch) -> list[int]:
    """Record the pid of every child started."""
    pids: list[int] = []
    start = mcapfork.Child.start

    def recording(self, *a, **k):
        start(self, *a, **k)
        pids.append(self._pid)

    monkeypatch.setattr(mcapfork.Child, "start", recording)
    return pids


def test_two_processes_write_what_one_writes(tmp_path, long_plan, monkeypatch):
    plan, prof = long_plan
    monkeypatch.setenv(mcapfork.DISABLE, "1")
    write_plan(plan, prof, PATH_TEXT, "small.csv", tmp_path / "one.mcap")
    monkeypatch.delenv(mcapfork.DISABLE)
    pids = _forks(monkeypatch)
    monkeypatch.setattr(trial, "FORK_MIN_SAMPLES", 0)
    write_plan(plan, prof, PATH_TEXT, "small.csv", tmp_path / "two.mcap")
    assert len(pids) == 1  # the cables and /tf were a child's
    one, two = _content(tmp_path / "one.mcap"), _content(tmp_path / "two.mcap")
    assert set(two[0]) == {"/plan/task", "/plan/joints", "/plan/cables", "/plan/motors", "/plan/path", "/tf"}
    for topic in one[0]:
        assert two[0][topic] == one[0][topic], topic
    assert two[1:] == one[1:]
    # the same chunks, placed elsewhere: the same size; our reader gives the same arrays
    assert (tmp_path / "two.mcap").stat().st_size == (tmp_path / "one.mcap").stat().st_size
    a, b = read_plan(tmp_path / "one.mcap").plan, read_plan(tmp_path / "two.mcap").plan
    for key in ("t", "position", "orientation", "joint_angle", "cable_length", "cable_velocity", "motor_position"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.mcap", "two.mcap"]


def test_an_error_in_the_child_is_raised_by_the_caller_and_leaves_nothing(tmp_path, long_plan, monkeypatch):
    plan, prof = long_plan
    monkeypatch.setattr(trial, "FORK_MIN_SAMPLES", 0)
    pids = _forks(monkeypatch)
    parent = os.getpid()
    tf = trial._write_tf

    def full_disk(*a, **k):
        if os.getpid() != parent:
            raise OSError(28, "No space left on device")
        return tf(*a, **k)

    monkeypatch.setattr(trial, "_write_tf", full_disk)
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep me")
    with pytest.raises(OSError, match="No space left on device") as exc:
        write_plan(plan, prof, PATH_TEXT, "p.csv", out)
    assert exc.value.errno == 28
    assert len(pids) == 1
    assert out.read_bytes() == b"keep me"
    assert [p.name for p in tmp_path.iterdir()] == ["x.mcap"]
    with pytest.raises(ChildProcessError):  # reaped
        os.waitpid(pids[0], os.WNOHANG)


def test_an_error_in_the_caller_stops_the_child_with_the_one_process_message(tmp_path, long_plan, monkeypatch):
    plan, prof = long_plan
    theta = plan.joint_angle.copy()
    theta[2 * trial.BLOCK + 5, 3] = np.inf  # in the third block, after the child has begun
    bad = plan.__class__(**{**plan.__dict__, "joint_angle": theta})
    monkeypatch.setenv(mcapfork.DISABLE, "1")
    with pytest.raises(ValueError) as one:
        write_plan(bad, prof, PATH_TEXT, "p.csv", tmp_path / "x.mcap")
    monkeypatch.delenv(mcapfork.DISABLE)
    monkeypatch.setattr(trial, "FORK_MIN_SAMPLES", 0)
    pids = _forks(monkeypatch)
    with pytest.raises(ValueError) as two:
        write_plan(bad, prof, PATH_TEXT, "p.csv", tmp_path / "x.mcap")
    assert str(two.value) == str(one.value) == f"sample {2 * trial.BLOCK + 5}: the plan's joint angle is not finite"
    assert len(pids) == 1
    with pytest.raises(ChildProcessError):
        os.waitpid(pids[0], os.WNOHANG)
    assert list(tmp_path.iterdir()) == []


def test_a_topic_is_written_by_one_process_only(tmp_path, monkeypatch):
    schema = {"type": "object"}
    with pytest.raises(RuntimeError, match="/b is written by another process"):
        with TrialWriter(tmp_path / "x.mcap", kind="plan") as w:
            w.add_topic("/a", "a", schema)
            w.add_topic("/b", "b", schema)
            assert w.fork(("/b",), lambda cw: cw.write("/b", 0.0, {"x": 1}))
            w.write("/b", 1.0, {"x": 2})
    assert list(tmp_path.iterdir()) == []
    # and the child may write its own topics only
    with pytest.raises(RuntimeError, match="/a is written by another process"):
        with TrialWriter(tmp_path / "y.mcap", kind="plan") as w:
            w.add_topic("/a", "a", schema)
            w.add_topic("/b", "b", schema)
            w.fork(("/b",), lambda cw: cw.write("/a", 0.0, {"x": 1}))
    assert list(tmp_path.iterdir()) == []
    with TrialWriter(tmp_path / "z.mcap", kind="plan") as w:
        w.add_topic("/a", "a", schema)
        w.add_topic("/b", "b", schema)
        w.fork(("/b",), lambda cw: [cw.write("/b", k * 0.1, {"x": k}) for k in range(5)])
        w.write("/a", 0.05, {"y": 1})
    msgs, _meta, _atts, stats = _content(tmp_path / "z.mcap")
    assert [json.loads(m[-1]) for m in msgs["/b"]] == [{"x": k} for k in range(5)]
    assert [json.loads(m[-1]) for m in msgs["/a"]] == [{"y": 1}]
    assert stats[0] == 6 and stats[1] == 0 and stats[2] == 400_000_000
