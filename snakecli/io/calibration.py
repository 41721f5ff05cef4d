"""Calibration files: the calibration trial (a plan trial with its poses and holds) and the
calibrated profile (see README, "snake calibrate").

:func:`write_calibration_trial` writes what ``snake calibrate plan`` made: an ordinary plan
trial (kind ``plan``, the trial format), whose ``info.calibration`` holds the poses, the hold
windows, the seed and the identification Jacobian's condition number; its ``path.csv`` attachment
lists the poses' tool points. :func:`calibrate_from_files` reads a calibration trial and its
recordings, fits the plant (:mod:`snakecli.core.calibration_fit`) and returns the calibrated
profile's text — the trial's profile with its ``plant:`` block filled in and a ``calibration:``
record (data files and their hashes, residuals, parameters with their uncertainties, date).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from snakecli.errors import InputError, TrialFormatError
from snakecli.io.mcapfile import sha256_of
from snakecli.io.plant import plant_to_dict, profile_text_with
from snakecli.io.profile import Profile


def write_calibration_trial(profile: Profile, out: str | Path, *, poses: int, hold_s: float, seed: int,
                            approach_deg: float = 0.0) -> dict[str, Any]:
    """Choose the poses, build the trial and write it; returns the summary (JSON-ready).
    ``approach_deg`` > 0: every hold approached from one side (README, "snake calibrate")."""
    from snakecli.core.calibration_plan import calibration_plan, choose_poses, one_sided_approach
    from snakecli.core.plan import summarize
    from snakecli.io.trial import write_plan

    robot = profile.robot
    ps = choose_poses(robot, profile.plant, poses, seed)
    approach = one_sided_approach(robot, ps.poses, np.radians(approach_deg)) if approach_deg > 0 else None
    plan, holds = calibration_plan(robot, ps.poses, hold_s, bounds=profile.bounds, approach=approach)
    cal = {"poses_rad": np.round(ps.poses, 12).tolist(), "holds_s": [[round(a, 6), round(b, 6)] for a, b in holds],
           "hold_s": hold_s, "seed": seed, "condition_number": ps.condition, "candidates": ps.candidates}
    if approach is not None:
        cal["approach"] = {"step_deg": float(approach_deg), "direction_deg": approach.angle_deg,
                           "consistent_cables": approach.consistent, "cables": int(3 * robot.geometry.sections),
                           "least_rate_mm_per_rad": approach.margin}
    plan = replace(plan, info={"calibration": cal})
    path_text = "# tool points of the calibration poses (snake calibrate plan)\nx,y,z\n" + "".join(
        f"{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}\n" for p in plan.waypoints[1:])
    write_plan(plan, profile, path_text, "calibration.csv", out)
    s = summarize(plan)
    return {"output": str(out), "profile": profile.name, "poses": int(ps.poses.shape[0]), "hold_s": hold_s,
            "seed": seed, "condition_number": ps.condition, "duration_s": s["duration_s"], "samples": s["samples"],
            "peak_tip_speed_mm_s": s["peak_tip_speed_mm_s"], "peak_joint_angle_deg": s["peak_joint_angle_deg"],
            "peak_motor_speed_rpm": s["peak_motor_speed_rpm"], **({"approach": cal["approach"]} if approach else {})}


def calibrate_from_files(trial: str | Path, recordings: list[str | Path], *, name: str | None = None) -> tuple[str, dict[str, Any]]:
    """Fit the plant from ``recordings`` (measurement MCAPs) of the calibration ``trial``.

    Returns (the calibrated profile's YAML text, the calibration record). Raises
    :class:`TrialFormatError` for a trial that is not a calibration trial, :class:`InputError`
    for a recording of another trial or too few holds.
    """
    from snakecli.core.calibration_fit import fit_plant, hold_means
    from snakecli.core.plant_sim import cable_displacements
    from snakecli.io.measurement import read_measurement
    from snakecli.io.trial import read_plan

    lp = read_plan(trial)
    cal = lp.plan.info.get("calibration")
    if not isinstance(cal, dict) or "holds_s" not in cal:
        raise TrialFormatError(f"{trial}: not a calibration trial (no info.calibration; make one with snake calibrate plan)")
    holds = [(float(a), float(b)) for a, b in cal["holds_s"]]
    plan = lp.plan
    starts = np.searchsorted(plan.t, [a + 1e-9 for a, _b in holds])
    delta = cable_displacements(plan.motor_position[np.minimum(starts, plan.samples - 1)], lp.profile.robot.actuation)
    trial_hash = sha256_of(trial)
    means, recs = [], []
    for path in recordings:
        m = read_measurement(path)
        want = m.meta.get("trial_sha256")
        if want and want != trial_hash:
            raise InputError(f"{path}: a recording of another trial ({m.meta.get('trial', '?')}), not of {trial}")
        hm = hold_means(m.t, m.position, m.ok, holds)
        means.append(hm)
        recs.append({"file": str(path), "sha256": sha256_of(path), "holds": int(hm.hold.size),
                     "points": int(hm.points.sum()), "outliers": int(hm.outliers.sum()),
                     "tracker": {"format": m.meta.get("format"), "source_file": m.meta.get("source_file")}})
    usable = sum(int(h.hold.size) for h in means)
    try:
        res = fit_plant(lp.profile.robot, lp.profile.plant, delta, means)
    except InputError as exc:
        raise InputError(f"{', '.join(map(str, recordings))}: {exc} of {len(holds)} in {trial}") from None
    plant = replace(res.plant, name=name or f"calibrated {_dt.date.today().isoformat()}")
    params = {p.name: p for p in res.parameters}

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x)))) if np.size(x) else 0.0

    record = {
        "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "trial": {"file": str(trial), "sha256": trial_hash, "poses": len(holds),
                  "condition_number": cal.get("condition_number")},
        "recordings": recs,
        "holds_used": usable,
        "residual_rms_before_mm": rms(res.residual_before),
        "residual_rms_after_mm": rms(res.residual_after),
        "residual_per_pose_before_mm": [round(float(x), 6) for x in res.residual_before],
        "residual_per_pose_after_mm": [round(float(x), 6) for x in res.residual_after],
        "chi2_reduced": res.chi2_reduced,
        "rigid_cables": res.rigid,
        "parameters": [p.as_json() for p in res.parameters],
        "unobservable": [{"singular_value": b["singular_value"], "combination": b["combination"]} for b in res.blind],
        "evaluations": res.iterations,
        "tracker_frames": _tracker_frames(res, recs),
    }
    if "compliance scale" in params:
        c = params["compliance scale"]
        record["stiffness_scale"] = {"value": 1.0 / c.value if c.value > 0 else None,
                                     "sigma": c.sigma / c.value ** 2 if c.value > 0 else None}
    text = profile_text_with(lp.profile.text, {"plant": plant_to_dict(plant), "calibration": _plain(record)})
    return text, record


def _tracker_frames(res, recs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The fitted tracker-to-robot frame of each recording with its 1σ (README, "snake calibrate":
    ``calibration.tracker_frames``; what ``snake evaluate --frame`` and ``plan --correct`` apply)."""
    from snakecli.io.frame import frame_record

    sigma = {p.name: p.sigma for p in res.parameters}
    out = []
    for r, (fr, rec) in enumerate(zip(res.frames, recs)):
        srot = [sigma.get(f"frame {r + 1} rotation {a}", float("nan")) for a in "xyz"]
        st = [sigma.get(f"frame {r + 1} translation {a}", float("nan")) for a in "xyz"]
        out.append(frame_record(fr, np.array(srot), np.array(st), rec))
    return out


def _plain(x: Any) -> Any:
    """JSON-like values with plain floats (numpy scalars and non-finite numbers made YAML-safe)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
