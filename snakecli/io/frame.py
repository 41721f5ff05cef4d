"""The tracker-to-robot frame from outside a trial (README, "Tracker", "Registration"): the
``calibration.tracker_frames`` record ``snake calibrate fit`` writes into a calibrated profile, or
a plain frame file with the same ``robot_from_tracker`` block.

``robot_from_tracker`` maps a tracker point to the robot frame: p_robot = rotation · p_tracker +
translation_mm (rotation 3×3, proper and orthonormal; or ``quaternion_xyzw``). :func:`read_frame`
reads either kind of file and says in one line what is wrong (:class:`~snakecli.errors.InputError`,
exit 3): no such file, not YAML, a profile without a calibration frame, a malformed transform.
:func:`frame_record` is the record the calibration writes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snakecli.core.evaluation.rigid import Rigid
from snakecli.errors import InputError

#: A rotation may be off orthonormal by this much (max |RᵀR − I|): YAML with 12+ digits is far closer.
ORTHONORMAL_TOL = 1e-6


@dataclass(frozen=True)
class TrackerFrame:
    """A known tracker-to-robot frame.

    robot_from_tracker: the transform; file: where it came from; kind: ``calibration`` (a
    calibrated profile's record) or ``file`` (a plain frame file); recording: the calibration
    recording it was fitted to (its tracker placement), or ""; sigma: the fit's 1σ
    (``rotation_vector_rad``, ``translation_mm`` of tracker_from_robot), or None.
    """

    robot_from_tracker: Rigid
    file: str
    kind: str
    recording: str = ""
    sigma: dict[str, list[float]] | None = None

    def describe(self) -> str:
        """One line for tables and summaries."""
        if self.kind == "calibration":
            return f"calibration frame of {self.file}" + (f" (fitted to {self.recording})" if self.recording else "")
        return f"frame file {self.file}"

    def as_json(self) -> dict[str, Any]:
        tr = self.robot_from_tracker
        return {"kind": self.kind, "file": self.file, "recording": self.recording or None,
                "robot_from_tracker": {"rotation": tr.rotation.tolist(), "translation_mm": tr.translation.tolist(),
                                       "quaternion_xyzw": tr.quaternion_xyzw().tolist()}}


def frame_record(tracker_from_robot: tuple[np.ndarray, np.ndarray], sigma_rotvec: np.ndarray, sigma_t: np.ndarray,
                 recording: dict[str, Any]) -> dict[str, Any]:
    """The ``calibration.tracker_frames`` entry of one recording: the fitted tracker_from_robot
    (rotation vector rad and translation mm, the fit's parameters, with their 1σ) and its inverse
    ``robot_from_tracker`` (what ``evaluate --frame`` applies), with the recording it belongs to."""
    from scipy.spatial.transform import Rotation

    R, t = (np.asarray(x, dtype=float) for x in tracker_from_robot)
    inv = Rigid(R, t).inverse()
    return {
        "recording": recording.get("file"), "sha256": recording.get("sha256"),
        "tracker": recording.get("tracker"),
        "robot_from_tracker": {"rotation": np.round(inv.rotation, 15).tolist(),
                               "translation_mm": np.round(inv.translation, 9).tolist(),
                               "quaternion_xyzw": np.round(inv.quaternion_xyzw(), 15).tolist()},
        "tracker_from_robot": {"rotation_vector_rad": np.round(Rotation.from_matrix(R).as_rotvec(), 15).tolist(),
                               "rotation_vector_sigma_rad": [float(s) for s in sigma_rotvec],
                               "translation_mm": np.round(t, 9).tolist(),
                               "translation_sigma_mm": [float(s) for s in sigma_t]},
    }


def _matrix(value: Any, where: str) -> np.ndarray:
    ok = (isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) and len(r) == 3 for r in value))
    if not ok:
        raise InputError(f"{where}: must be a 3×3 matrix [[r11, r12, r13], [..], [..]], got {_short(value)}")
    return _numbers(np.array(value, dtype=object).ravel().tolist(), where).reshape(3, 3)


def _numbers(value: Any, where: str, size: int | None = None) -> np.ndarray:
    from snakecli.io.yamlsafe import finite

    if not isinstance(value, list) or (size is not None and len(value) != size):
        raise InputError(f"{where}: must be a list of {size} numbers, got {_short(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{where}: must hold numbers only, got {_short(v)}")
        x = finite(v)
        if not np.isfinite(x):
            raise InputError(f"{where}: must hold finite numbers, got {_short(v)}")
        out.append(x)
    return np.array(out)


def _short(v: Any) -> str:
    from snakecli.io.yamlsafe import quote

    return quote(v, 80)


def parse_transform(block: Any, where: str) -> Rigid:
    """A ``robot_from_tracker`` block: ``rotation`` (3×3) or ``quaternion_xyzw`` (4, unit), and
    ``translation_mm`` (3). Raises InputError naming ``where`` and the key."""
    if not isinstance(block, dict):
        raise InputError(f"{where}: must be a mapping with rotation (3×3) and translation_mm ([3]), got {_short(block)}")
    unknown = set(block) - {"rotation", "quaternion_xyzw", "translation_mm"}
    if unknown:
        raise InputError(f"{where}: unknown key {sorted(map(str, unknown))[0]!r} (allowed: rotation or quaternion_xyzw, "
                         f"translation_mm)")
    if "translation_mm" not in block:
        raise InputError(f"{where}.translation_mm: missing (the robot-frame position of the tracker's origin, [3] mm)")
    t = _numbers(block["translation_mm"], f"{where}.translation_mm", 3)
    if "rotation" in block:
        R = _matrix(block["rotation"], f"{where}.rotation")
        dev = float(np.abs(R.T @ R - np.eye(3)).max())
        if dev > ORTHONORMAL_TOL:
            raise InputError(f"{where}.rotation: not orthonormal (max |RᵀR − I| = {dev:.3g}, allowed ≤ {ORTHONORMAL_TOL:g})")
        if np.linalg.det(R) < 0:
            raise InputError(f"{where}.rotation: a reflection (det −1); a frame is a proper rotation (det +1)")
        if "quaternion_xyzw" in block:
            q = _numbers(block["quaternion_xyzw"], f"{where}.quaternion_xyzw", 4)
            from scipy.spatial.transform import Rotation

            if np.linalg.norm(q) == 0 or Rigid(R, t).angle_to(Rigid(Rotation.from_quat(q).as_matrix(), t)) > 1e-6:
                raise InputError(f"{where}: rotation and quaternion_xyzw disagree; give one of them")
        return Rigid(R, t)
    if "quaternion_xyzw" not in block:
        raise InputError(f"{where}: give rotation (3×3) or quaternion_xyzw ([x, y, z, w])")
    q = _numbers(block["quaternion_xyzw"], f"{where}.quaternion_xyzw", 4)
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > 1e-6:
        raise InputError(f"{where}.quaternion_xyzw: not a unit quaternion (norm {n:.9g})")
    from scipy.spatial.transform import Rotation

    return Rigid(Rotation.from_quat(q).as_matrix(), t)


def read_frame(path: str | Path) -> TrackerFrame:
    """The tracker-to-robot frame of ``path``: a calibrated profile (its
    ``calibration.tracker_frames``, the first recording's) or a plain frame file
    (``robot_from_tracker:`` at the top). Raises InputError (one line) on anything else."""
    from snakecli.io.profile import load_yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file (give a calibrated profile from snake calibrate fit, or a frame file "
                         f"with robot_from_tracker: {{rotation, translation_mm}})")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot be read as text ({exc.__class__.__name__})") from None
    data = load_yaml(text, str(p), error=InputError)
    return frame_from_data(data, str(p))


def frame_from_data(data: Any, source: str) -> TrackerFrame:
    """The frame in a parsed calibrated profile or frame file (``source`` names it in messages)."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: not a calibrated profile nor a frame file (a mapping with calibration: or "
                         f"robot_from_tracker:)")
    if "robot_from_tracker" in data:
        return TrackerFrame(parse_transform(data["robot_from_tracker"], f"{source}: robot_from_tracker"), source, "file")
    cal = data.get("calibration")
    if cal is None:
        raise InputError(f"{source}: no calibration: record and no robot_from_tracker: (give the profile snake "
                         f"calibrate fit wrote, or a frame file)")
    found = calibration_frame(cal, source)
    if found is None:
        raise InputError(f"{source}: calibration: has no tracker_frames (the tracker's frame is written by snake "
                         f"calibrate fit: fit again to get it)")
    return found


def calibration_frame(cal: Any, source: str) -> TrackerFrame | None:
    """The tracker frame of a profile's ``calibration:`` record (the first recording's), None when
    the record has none (a profile calibrated before the frame was written)."""
    if not isinstance(cal, dict) or "tracker_frames" not in cal:
        return None
    frames = cal["tracker_frames"]
    if not isinstance(frames, list) or not frames or not isinstance(frames[0], dict):
        raise InputError(f"{source}: calibration.tracker_frames: must be a list of frames, one per calibration recording")
    first = frames[0]
    tr = parse_transform(first.get("robot_from_tracker"), f"{source}: calibration.tracker_frames[0].robot_from_tracker")
    sig = None
    tfr = first.get("tracker_from_robot")
    if isinstance(tfr, dict):
        sig = {k: tfr[k] for k in ("rotation_vector_sigma_rad", "translation_sigma_mm") if k in tfr}
    rec = first.get("recording")
    return TrackerFrame(tr, source, "calibration", recording=str(rec) if rec else "", sigma=sig)
