"""Measurement files (MCAP, kind ``measurement``) and the trial references they are judged by.

Contract (README, "Trial format"): topic ``/tracker/points``, one message a tracker row,
``t`` (s since the trial's start after alignment; may be negative before it), ``position`` [3] mm
in the tracker's frame, ``status`` (``ok`` or the tracker's flag), ``source_time`` (the time
token as found in the export, or null); extra fields ``line`` (line in the export, or null).
Metadata record ``snake.measurement``: ``source_file``, ``format``, ``units``, ``time_offset_s``
(the export-clock time of the trial's start, relative to the export's first row), ``rate_hz``,
``points`` (good points), ``dropped`` (rows not good: flagged or lost beam, whether or not they
are in the file), plus ``time_alignment`` (``fit``, ``onset``, ``option``, ``truth`` or ``none``),
``units_source``, ``time_source``, ``first_source_time``, ``trial`` and ``trial_sha256`` when aligned to
a trial, and ``log_time_zero_s`` (log_time = (t − log_time_zero_s) ns, so it is never negative).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from snakecli.errors import TrialFormatError
from snakecli.io.mcapfile import MAX_TIME_S, TrialWriter, dumps, finite_column, open_mcap
from snakecli.io.files import output_file

TOPIC = "/tracker/points"
SCHEMA_NAME = "snake.tracker.Point"
POINT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_NAME,
    "description": "One laser-tracker point of a measurement (snake measure).",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "s since the trial's start after time alignment"},
        "position": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
                     "description": "x, y, z in the tracker's frame, mm"},
        "status": {"type": "string", "description": "'ok' or the tracker's flag"},
        "source_time": {"type": ["string", "null"], "description": "time stamp as found in the export"},
        "line": {"type": ["integer", "null"], "description": "line number in the export"},
    },
    "required": ["t", "position", "status", "source_time"],
}
REQUIRED_META = ("source_file", "format", "units", "time_offset_s", "rate_hz", "points", "dropped")


@dataclass(frozen=True)
class Measurement:
    """A measurement read back.

    Attributes:
        path: the file.  t: (n,) s.  position: (n, 3) mm, tracker frame.  status: (n,) str.
        source_time: (n,) str or None.  meta: the ``snake.measurement`` record (strings).
        snake: the ``snake`` record.  extra: other metadata records (e.g. ``snake.truth``).
    """

    path: Path
    t: np.ndarray
    position: np.ndarray
    status: tuple[str, ...]
    source_time: tuple[Any, ...]
    meta: dict[str, str]
    snake: dict[str, str]
    extra: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def ok(self) -> np.ndarray:
        """(n,) bool, good points."""
        return np.array([s == "ok" for s in self.status], dtype=bool)

    @property
    def dropped(self) -> int:
        """Tracker-dropped rows (the metadata's count; at least the flagged rows in the file)."""
        try:
            d = int(self.meta["dropped"])
        except (KeyError, ValueError):
            d = 0
        return max(d, int(np.count_nonzero(~self.ok)))

    @property
    def time_offset_s(self) -> float:
        return float(self.meta.get("time_offset_s", "0") or 0.0)


def write_measurement(path: str | os.PathLike, t: np.ndarray, position_mm: np.ndarray, status: list[str] | tuple[str, ...],
                      source_time: list | tuple | None, meta: Mapping[str, Any], *, source: str | os.PathLike | None = None,
                      lines: np.ndarray | None = None, extra_records: Mapping[str, Mapping[str, Any]] | None = None,
                      lineage: Mapping[str, str] | None = None) -> Path:
    """Write a measurement MCAP atomically (nothing is left on failure). Rows with non-finite
    coordinates are not written (they are counted in ``meta['dropped']`` by the caller).
    ``lineage``: the trial's keys for the ``snake`` record (:func:`snakecli.io.lineage.metadata`)."""
    t = np.asarray(t, dtype=float)
    P = np.asarray(position_mm, dtype=float)
    keep = np.all(np.isfinite(P), axis=1) & np.isfinite(t)
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise ValueError(f"measurement metadata lacks {missing}")
    t_zero = float(min(0.0, t[keep].min())) if keep.any() else 0.0
    with output_file(path), TrialWriter(path, kind="measurement", source=source, metadata=lineage) as w:
        w.add_topic(TOPIC, SCHEMA_NAME, POINT_SCHEMA)
        st = source_time if source_time is not None else [None] * len(t)
        for k in np.nonzero(keep)[0]:
            msg = {"t": float(t[k]), "position": [float(v) for v in P[k]], "status": str(status[k]),
                   "source_time": None if st[k] is None else str(st[k]),
                   "line": None if lines is None else int(lines[k])}
            w.write_raw(TOPIC, int(round((t[k] - t_zero) * 1e9)), dumps(msg))
        rec = {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in meta.items()}
        rec["log_time_zero_s"] = repr(t_zero)
        w.add_metadata("snake.measurement", rec)
        for name, data in (extra_records or {}).items():
            w.add_metadata(name, data)
    return Path(path)


def read_measurement(path: str | os.PathLike) -> Measurement:
    """Read a measurement MCAP and check its contract (:class:`TrialFormatError`)."""
    f = open_mcap(path, kind="measurement", fields={TOPIC: ("t", "position", "status", "source_time")})
    if "snake.measurement" not in f.metadata:
        raise TrialFormatError(f"{path}: metadata record snake.measurement is missing")
    meta = f.metadata["snake.measurement"]
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise TrialFormatError(f"{path}: snake.measurement lacks {', '.join(missing)}")
    if TOPIC not in f.columns:
        raise TrialFormatError(f"{path}: topic {TOPIC} is missing or empty")
    try:
        t = finite_column(f, TOPIC, "t", limit=MAX_TIME_S)
        P = finite_column(f, TOPIC, "position", 3)
        if P.shape[0] != t.size or any(s is None for s in f.column(TOPIC, "status")):
            raise ValueError("a message lacks position [3] or status")
        status = tuple(str(s) for s in f.column(TOPIC, "status"))
        stime = tuple(f.column(TOPIC, "source_time"))
    except (KeyError, TypeError, ValueError) as exc:
        raise TrialFormatError(f"{path}: a {TOPIC} message lacks t, position [3] or status ({exc})") from None
    order = np.argsort(t, kind="stable")
    extra = {k: v for k, v in f.metadata.items() if k not in ("snake", "snake.measurement")}
    return Measurement(path=Path(path), t=t[order], position=P[order], status=tuple(status[i] for i in order),
                       source_time=tuple(stime[i] for i in order), meta=dict(meta), snake=dict(f.snake), extra=extra)


# -- trial references ----------------------------------------------------------------------
def load_reference(path: str | os.PathLike):
    """The :class:`~snakecli.core.evaluation.Reference` of a plan trial (``snake plan`` output)."""
    from snakecli.core.evaluation.reference import Reference
    from snakecli.io.trial import read_plan_track

    return Reference.from_plan(read_plan_track(path))


def load_tip_source(path: str | os.PathLike, *, station: bool = False):
    """True tip for the simulated tracker: ``/sim/tip`` of a simulation, else ``/plan/task`` of a
    plan. Returns t (K,) s, position (K, 3) mm (robot frame) and the kind; with ``station`` also
    the robot point a tracker of the session is placed around: the straight tool point of the
    file's profile (``profile.yaml`` attachment; None without one), the same for every trial of
    one robot."""
    f = open_mcap(path, kind=("simulation", "plan"),
                  fields={"/sim/tip": ("t", "position"), "/plan/task": ("t", "position")})
    topic = "/sim/tip" if f.kind == "simulation" else "/plan/task"
    try:
        t = finite_column(f, topic, "t", limit=MAX_TIME_S)
        P = finite_column(f, topic, "position", 3)
    except (KeyError, TypeError, ValueError) as exc:
        raise TrialFormatError(f"{path}: {topic} messages lack t or position [3] ({exc})") from None
    order = np.argsort(t, kind="stable")
    t, P = t[order], P[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    if keep.sum() < 2:
        raise TrialFormatError(f"{path}: {topic} has fewer than 2 samples")
    if not station:
        return t[keep], P[keep], f.kind
    return t[keep], P[keep], f.kind, _straight_tool_point(f)


def _straight_tool_point(f) -> np.ndarray | None:
    """(0, 0, straight length) of the profile attached to ``f``, mm; None when it has none or it
    does not parse (the caller falls back to the trial's own tip)."""
    from snakecli.errors import ProfileError
    from snakecli.io.profile import parse_profile

    data = f.attachments.get("profile.yaml")
    if data is None:
        return None
    try:
        prof = parse_profile(data.decode("utf-8"), source=f"{f.path}:profile.yaml")
    except (ProfileError, UnicodeDecodeError):
        return None
    return np.array([0.0, 0.0, prof.robot.geometry.straight_length])

