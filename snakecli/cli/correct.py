"""``snake plan PATH --correct RECORDING.mcap [--gain 0.5]``: one step of iterative learning control.

The recording names its trial (README, "Trial format", "Lineage"); the trial must be a two-level
plan of the same path file (the same bytes). Its error, in the robot frame as ``snake evaluate``
puts it there — through a known tracker frame (the plan's profile's calibration frame, or
``--frame``; ``evaluate --frame``) or else by the registration onto the desired path — and on the
trial's clock by the estimated time offset, minus the trial's desired tip at the same times, is learnt by
:mod:`snakecli.core.ilc` (mapped onto the trial's samples, zero-phase low-pass, −gain × error on
top of the offsets the trial already carried), faded in over the lead-in (the plan starts at the
start pose), and mapped onto the new plan's samples by where on the path they are
(:func:`snakecli.core.two_level.progress_coordinate`). See README, "Learning from trials".
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from snakecli.errors import InputError


@dataclass
class Learning:
    """A learning step read from a recording: the offsets on the recorded trial's samples and
    where they came from. :meth:`offsets_on` maps them onto a new plan's task samples."""

    u: np.ndarray  # (N,) progress coordinate of the recorded trial's samples
    offsets: np.ndarray  # (N, 3) mm, the new cumulative offsets on those samples
    iteration: int
    gain: float
    cutoff_hz: float
    trial_id: str
    lineage: str
    recordings: list[dict[str, Any]] = field(default_factory=list)
    error_rms_mm: float = 0.0
    frame: str = "registered onto the desired path (rigid best fit)"  # which robot frame the error was taken in

    def offsets_on(self, task) -> np.ndarray:
        from snakecli.core.two_level import progress_coordinate

        u = progress_coordinate(task.t, task.segment, task.position)
        return np.stack([np.interp(u, self.u, self.offsets[:, d]) for d in range(3)], axis=1)

    def record(self) -> dict[str, Any]:
        """What the new trial's ``info["correction"]`` gets (besides its offsets and figures)."""
        return {"iteration": self.iteration, "gain": self.gain, "cutoff_hz": self.cutoff_hz,
                "of_trial": self.trial_id, "lineage": self.lineage, "recordings": self.recordings,
                "learnt_error_rms_mm": self.error_rms_mm, "frame": self.frame}

    def metadata(self) -> dict[str, str]:
        """The ``snake`` metadata keys of a corrected trial (README, "kind = plan")."""
        import json

        return {"correction_iteration": str(self.iteration), "correction_of_trial": self.trial_id,
                "correction_lineage": self.lineage, "correction_recordings": json.dumps(self.recordings)}


def _ramp(u: np.ndarray, lead_in: bool) -> np.ndarray:
    """1 on the path; over the lead-in (u in [0, 1]) a smoothstep from 0 at the start pose."""
    if not lead_in:
        return np.ones_like(u)
    x = np.clip(u, 0.0, 1.0)
    return np.where(u >= 1.0, 1.0, x * x * (3.0 - 2.0 * x))


def prepare_correction(recording: Path, path: Path, path_text: str, *, gain: float, frame: Any = None) -> Learning:
    """Read ``recording`` and its trial, check both belong to ``path`` and learn one step.

    ``frame``: a known :class:`~snakecli.io.frame.TrackerFrame` to map the recording into the robot
    frame (as ``snake evaluate --frame``); None: registered onto the desired path, as by default.

    Raises InputError (exit 3): a recording of another path, a trial that is not a two-level
    plan, a gain outside (0, 1], a recording that cannot be registered.
    """
    import json

    from snakecli.core import ilc
    from snakecli.core.evaluation import evaluate_accuracy
    from snakecli.core.two_level import progress_coordinate
    from snakecli.errors import EvaluationError
    from snakecli.io import lineage
    from snakecli.io.measurement import load_reference, read_measurement
    from snakecli.io.trial import read_correction, read_plan_track

    if not (0 < gain <= 1):
        raise InputError(f"--gain must be in (0, 1], got {gain:g}")
    m = read_measurement(recording)
    ref = lineage.in_file(m.path, m.snake, fallback=m.meta)
    if not ref.known:
        raise InputError(f"{recording}: the recording names no trial: --correct learns from a recording of a trial "
                         f"of {path.name} (import it with --trial)")
    trial, _tref = lineage.find_trial(ref, m.path)
    track = read_plan_track(trial)
    meta = track.metadata
    want = hashlib.sha256(path_text.encode()).hexdigest()
    if meta.get("source_sha256") != want:
        raise InputError(f"{recording}: recorded from trial {trial} of path {meta.get('path_name', '?')}, not of {path} "
                         f"(another path file, or another version of it): --correct needs a recording of {path.name}")
    if meta.get("method") != "two-level":
        raise InputError(f"{recording}: its trial {trial} is a {meta.get('method')} plan; --correct learns on two-level plans")
    reference = load_reference(trial)
    ok = m.ok
    try:
        res = evaluate_accuracy(m.t[ok], m.position[ok], reference, dropped=m.dropped, register_frames=frame is None,
                                frame=None if frame is None else frame.robot_from_tracker)
    except EvaluationError as exc:
        raise InputError(f"{recording} against {trial}: {exc}") from None
    # every good point (the lead-in too) in the robot frame, on the trial's clock, as evaluate puts it there
    q = res.transform.apply(m.position[ok])
    t_meas = m.t[ok] - res.time_offset_s
    inside = (t_meas >= track.t[0]) & (t_meas <= track.t[-1])
    if np.count_nonzero(inside) < 10:
        raise InputError(f"{recording}: fewer than 10 tracker points fall within trial {trial}'s time")
    err = q[inside] - reference.position_at(t_meas[inside])
    prev = read_correction(trial)
    if prev is None:
        prev = np.zeros((track.t.size, 3))
    step = ilc.learning_step(track.t, prev, t_meas[inside], err, gain=gain)
    u = progress_coordinate(track.t, track.segment, track.position)
    offsets = prev + _ramp(u, track.lead_in)[:, None] * (step.offsets - prev)
    try:
        info = json.loads(meta.get("info", "{}"))
    except json.JSONDecodeError:
        info = {}
    before = info.get("correction") or {}
    trial_id = meta.get("trial_id", "")
    recs = list(before.get("recordings", [])) + [{
        "file": Path(recording).name, "sha256": hashlib.sha256(Path(recording).read_bytes()).hexdigest(),
        "trial_id": trial_id, "trial": Path(trial).name, "gain": gain}]
    return Learning(u=u, offsets=offsets, iteration=int(meta.get("correction_iteration", "0")) + 1, gain=float(gain),
                    cutoff_hz=ilc.CUTOFF_HZ, trial_id=trial_id, lineage=meta.get("correction_lineage", trial_id),
                    recordings=recs, error_rms_mm=float(np.sqrt(np.mean(np.sum(err ** 2, axis=1)))),
                    **({} if frame is None else {"frame": frame.describe()}))
