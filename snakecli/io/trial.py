"""Plan trial files (kind ``plan``): :func:`write_plan` and :func:`read_plan`.

The contract (README, "Trial format"): four ``/plan/*`` topics on one ``t`` grid, ``/plan/path`` and
``/tf`` for Foxglove, the exact profile and path attached, metadata ``snake``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from snakecli.core.kinematics import section_frames
from snakecli.core.plan import Plan
from snakecli.core.so3 import quat_from_matrix
from snakecli.errors import TrialFormatError
from snakecli.io import schemas
from snakecli.io.lineage import plan_trial_id
from snakecli.io.mcapfile import BLOCK, MAX_TIME_S, McapFile, TrialWriter, dumps, every, finite_column, open_mcap
from snakecli.io.profile import Profile, parse_profile
from snakecli.io.yamlsafe import quote

PLAN_TOPICS = ("/plan/task", "/plan/joints", "/plan/cables", "/plan/motors")


#: metadata key of the model's joint-1 proximal hole offset, mm (written by every plan since it is a profile key)
FIRST_OFFSET_KEY = "first_proximal_hole_offset_mm"
#: default rate of the Foxglove ``/tf`` topic, Hz (a display rate: the frames of every sample add nothing to see)
TF_RATE_HZ = 20.0


def tf_every(control_period: float, rate_hz: float) -> int:
    """Every how many samples a ``/tf`` message goes out for ``rate_hz`` (≥ 1: at most every sample)."""
    if not rate_hz > 0:
        raise ValueError("the /tf rate must be > 0 Hz")
    return max(1, int(round(1.0 / (rate_hz * control_period))))


#: The attachment of a corrected trial (``snake plan --correct``): its cumulative task offsets.
CORRECTION_ATTACHMENT = "correction.csv"
CORRECTION_HEADER = "t_s,segment,dx_mm,dy_mm,dz_mm"


def correction_csv(plan: Plan, offsets: np.ndarray) -> str:
    """The offsets (N, 3) mm of every sample of ``plan`` as CSV (``CORRECTION_HEADER``)."""
    rows = [CORRECTION_HEADER]
    for t, k, o in zip(plan.t.tolist(), plan.segment.tolist(), np.asarray(offsets, dtype=float).tolist()):
        rows.append(f"{t:.6f},{k},{o[0]:.6f},{o[1]:.6f},{o[2]:.6f}")
    return "\n".join(rows) + "\n"


def read_correction(path: str | Path) -> np.ndarray | None:
    """The cumulative task offsets (N, 3) mm a trial carried (its ``correction.csv``), or None for a
    trial planned without ``--correct``. Raises :class:`TrialFormatError` if it is malformed."""
    f = open_mcap(path, kind="plan", fields={"/plan/task": ("t",)})
    data = f.attachments.get(CORRECTION_ATTACHMENT)
    if data is None:
        return None
    lines = data.decode().strip().splitlines()
    try:
        if lines[0].strip() != CORRECTION_HEADER:
            raise ValueError(f"header {lines[0]!r}")
        off = np.array([[float(x) for x in ln.split(",")[2:5]] for ln in lines[1:]], dtype=float).reshape(-1, 3)
    except (ValueError, IndexError) as exc:
        raise TrialFormatError(f"{f.path}: attachment {CORRECTION_ATTACHMENT} is malformed: {exc}") from None
    if off.shape[0] != len(f.column("/plan/task", "t")) or not np.isfinite(off).all():
        raise TrialFormatError(f"{f.path}: attachment {CORRECTION_ATTACHMENT} does not have one finite row per sample")
    return off


def write_plan(plan: Plan, profile: Profile, path_text: str, path_name: str, out: str | Path, *,
               extra_metadata: dict[str, Any] | None = None, tf: bool = True, tf_rate: float = TF_RATE_HZ) -> Path:
    """Write ``plan`` as a self-contained MCAP trial file (atomically). Returns the path.

    Written in blocks of :data:`BLOCK` samples (rounded as below, each message encoded straight
    from the numpy rows), so memory is bounded by a block and a few MCAP chunks. ``/tf`` goes out
    every :func:`tf_every` samples (``tf_rate`` Hz, at most every sample; the last sample always):
    the rate is in the metadata (``tf_rate_hz``).
    """
    out = Path(out)
    T = float(plan.control_period)
    meta: dict[str, Any] = {
        "method": plan.method,
        "control_period_s": repr(T),
        "profile_name": profile.name,
        "path_name": Path(path_name).name,
        "limits": json.dumps(profile.robot.limits.as_json()),
        "samples": str(plan.samples),
        "duration_s": repr(plan.duration),
        "lead_in": "true" if plan.lead_in else "false",
        "waypoints": json.dumps(np.asarray(plan.waypoints).tolist()),
        "info": json.dumps(plan.info),
        "trial_id": plan_trial_id(plan),  # README, "Trial format", "Lineage"
        # derived from the path file: the hash of its exact bytes (also attached as path.csv)
        "source_sha256": hashlib.sha256(path_text.encode()).hexdigest(),
    }
    if "tolerance_mm" in plan.info:
        meta["tolerance_mm"] = repr(float(plan.info["tolerance_mm"]))
    # the model the plan was made with: joint 1's proximal hole offset (absent from older trials,
    # whose joint 1 had the offset of the others; see :func:`as_planned`)
    meta[FIRST_OFFSET_KEY] = repr(float(profile.robot.geometry.proximal_offsets[0]))
    k_tf = tf_every(T, tf_rate) if tf else 0
    if tf:
        meta["tf_rate_hz"] = repr(1.0 / (k_tf * T))
    meta.update(extra_metadata or {})
    corr = plan.info.get("correction")
    if isinstance(corr, dict) and "offsets_mm" in corr:  # the offsets as an attachment, not in the metadata
        offsets = np.asarray(corr["offsets_mm"], dtype=float)
        meta["info"] = json.dumps({**plan.info, "correction": {k: v for k, v in corr.items() if k != "offsets_mm"}})
    else:
        offsets = None
    with TrialWriter(out, kind="plan", metadata=meta) as w:
        w.attach("profile.yaml", "application/yaml", profile.text.encode())
        w.attach("path.csv", "text/csv", path_text.encode())
        if offsets is not None:
            w.attach(CORRECTION_ATTACHMENT, "text/csv", correction_csv(plan, offsets).encode())
        w.add_topic("/plan/task", "snake.plan.Task", schemas.PLAN_TASK)
        w.add_topic("/plan/joints", "snake.plan.Joints", schemas.PLAN_JOINTS)
        w.add_topic("/plan/cables", "snake.plan.Cables", schemas.PLAN_CABLES)
        w.add_topic("/plan/motors", "snake.plan.Motors", schemas.PLAN_MOTORS)
        w.add_topic("/plan/path", "foxglove.SceneUpdate", schemas.FOXGLOVE_SCENE_UPDATE)
        if tf:
            w.add_topic("/tf", "foxglove.FrameTransforms", schemas.FOXGLOVE_FRAME_TRANSFORMS)
        w.write("/plan/path", 0.0, _scene_path(plan.waypoints))
        blocks = [slice(lo, min(lo + BLOCK, plan.samples)) for lo in range(0, plan.samples, BLOCK)]
        tf_idx = every(plan.samples, k_tf) if tf else None

        def child_topics(cw: TrialWriter) -> None:  # a child process's share, when there is one
            for sl in blocks:
                _write_block(cw, plan, sl, ("/plan/cables",), check=False)
            if tf_idx is not None:
                _write_tf(cw, plan, profile.robot.geometry, tf_idx)

        # the cables and /tf (about half of the encoding) by a child process, the rest here
        w.fork(("/plan/cables", "/tf") if tf else ("/plan/cables",), child_topics,
               worth=plan.samples >= FORK_MIN_SAMPLES)
        for sl in blocks:
            _write_block(w, plan, sl, ("/plan/task", "/plan/joints", "/plan/motors"))
    return out


#: a plan this long has its cables and /tf encoded by a child process (``TrialWriter.fork``): the
#: fork and the copy back cost a few ms
FORK_MIN_SAMPLES = 2048


#: the decimals each /plan array is written with (sub-nanometre detail), in the order they are checked
_DIGITS = {"position": 9, "velocity": 9, "acceleration": 9, "orientation": 12, "joint angle": 12,
           "joint velocity": 12, "cable length": 9, "cable change": 12, "cable velocity": 12}


def _write_block(w: TrialWriter, plan: Plan, sl: slice, topics: tuple[str, ...] = PLAN_TOPICS, *,
                 check: bool = True) -> None:
    """The ``topics`` (of the four /plan ones) of samples ``sl``, rounded to keep sub-nanometre
    detail (smaller files). ``check``: refuse a block with a non-finite number in any of the four
    (whichever topics are written here), so every process of a file refuses the same block."""
    t = plan.t[sl]
    tl = t.tolist()
    ns = np.rint(t * 1e9).astype(np.int64).tolist()
    wanted = set()
    if "/plan/task" in topics:
        wanted |= {"position", "velocity", "acceleration", "orientation"}
    if "/plan/joints" in topics:
        wanted |= {"joint angle", "joint velocity"}
    if "/plan/cables" in topics:
        wanted |= {"cable length", "cable change", "cable velocity"}
    r = {}
    for name, d in _DIGITS.items():
        if not (check or name in wanted):
            continue
        a = r[name] = np.round(getattr(plan, name.replace(" ", "_"))[sl], d)
        if check and not np.isfinite(a).all():  # JSON has no NaN: never write a trial that cannot be read back
            k = int(np.nonzero(~np.isfinite(a).all(axis=1))[0][0]) + (sl.start or 0)
            raise ValueError(f"sample {k}: the plan's {name} is not finite")
    n = len(tl)
    if "/plan/task" in topics:
        pos, vel, acc, ori = r["position"], r["velocity"], r["acceleration"], r["orientation"]
        seg, res = plan.segment[sl].tolist(), plan.ik_residual[sl].tolist()
        lead = bool(plan.lead_in)
        w.write_raw_many("/plan/task", ns, [
            dumps({"t": tl[k], "position": pos[k], "velocity": vel[k], "acceleration": acc[k], "orientation": ori[k],
                   "segment": seg[k], "lead_in": lead and seg[k] == 0, "ik_residual_mm": res[k]}) for k in range(n)])
    if "/plan/joints" in topics:
        ang, jvel = r["joint angle"], r["joint velocity"]
        w.write_raw_many("/plan/joints", ns, [dumps({"t": tl[k], "angle": ang[k], "velocity": jvel[k]}) for k in range(n)])
    if "/plan/cables" in topics:
        L, dL, Lv = r["cable length"], r["cable change"], r["cable velocity"]
        w.write_raw_many("/plan/cables", ns, [dumps({"t": tl[k], "length": L[k], "change": dL[k], "velocity": Lv[k]})
                                              for k in range(n)])
    if "/plan/motors" in topics:
        qc, rpm = np.ascontiguousarray(plan.motor_position[sl]), np.ascontiguousarray(plan.motor_velocity[sl])
        sms = plan.segment_ms[sl].tolist()
        nodes = np.ascontiguousarray(plan.nodes)
        w.write_raw_many("/plan/motors", ns, [dumps({"t": tl[k], "node": nodes, "position": qc[k], "velocity": rpm[k],
                                                     "segment_ms": sms[k]}) for k in range(n)])


def _write_tf(w: TrialWriter, plan: Plan, geometry, idx: np.ndarray) -> None:
    """``/tf`` (foxglove.FrameTransforms, metres) of the samples ``idx``: the section frames and the tip."""
    R, o = section_frames(plan.joint_angle[idx], geometry)
    q = quat_from_matrix(R).tolist()
    o = (o / 1000.0).tolist()
    names = [f"section_{i + 1}" for i in range(geometry.sections)] + ["tip"]
    for j, k in enumerate(idx.tolist()):
        tk = float(plan.t[k])
        ns = int(round(tk * 1e9))
        stamp = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
        ok, qk = o[j], q[j]
        w.write_raw("/tf", ns, dumps({"transforms": [
            {"timestamp": stamp, "parent_frame_id": "base", "child_frame_id": names[i],
             "translation": {"x": ok[i][0], "y": ok[i][1], "z": ok[i][2]},
             "rotation": {"x": qk[i][0], "y": qk[i][1], "z": qk[i][2], "w": qk[i][3]}}
            for i in range(len(names))]}))


def _scene_path(waypoints: np.ndarray) -> dict[str, Any]:
    pts = [{"x": p[0] / 1000.0, "y": p[1] / 1000.0, "z": p[2] / 1000.0} for p in np.asarray(waypoints).tolist()]
    zero = {"sec": 0, "nsec": 0}
    return {"deletions": [], "entities": [{
        "timestamp": zero, "frame_id": "base", "id": "desired_path", "lifetime": zero, "frame_locked": True,
        "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "triangles": [], "texts": [],
        "models": [],
        "lines": [{"type": 0, "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
                   "thickness": 2.0, "scale_invariant": True, "points": pts,
                   "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 1.0}, "colors": [], "indices": []}],
    }]}


@dataclass(frozen=True)
class LoadedPlan:
    """A plan trial read back: the plan, the attached profile and path text, the metadata."""

    plan: Plan
    profile: Profile
    path_text: str
    path: Path
    metadata: dict[str, str]


#: the fields read back from each /plan topic (every one the contract names, and the extras we write)
PLAN_FIELDS = {
    "/plan/task": ("t", "position", "velocity", "acceleration", "orientation", "segment", "ik_residual_mm"),
    "/plan/joints": ("t", "angle", "velocity"),
    "/plan/cables": ("t", "length", "change", "velocity"),
    "/plan/motors": ("t", "node", "position", "velocity", "segment_ms"),
}


def read_plan(path: str | Path) -> LoadedPlan:
    """Read a plan trial file back into the same arrays. Raises :class:`TrialFormatError`."""
    f = open_mcap(path, kind="plan", fields=PLAN_FIELDS)
    return _plan_from(f)


@dataclass(frozen=True)
class PlanTrack:
    """The planned tip of a trial, as evaluation needs it: t (N,) s, position (N, 3) mm, segment
    (N,), waypoints (M, 3) mm, lead_in, and the ``snake`` metadata (duck-types as a
    :class:`~snakecli.core.plan.Plan` for :meth:`snakecli.core.evaluation.Reference.from_plan`)."""

    t: np.ndarray
    position: np.ndarray
    segment: np.ndarray
    waypoints: np.ndarray
    lead_in: bool
    metadata: dict[str, str]


def read_plan_track(path: str | Path) -> PlanTrack:
    """Only ``/plan/task``'s ``t``, ``position`` and ``segment`` of a plan trial, and its metadata."""
    f = open_mcap(path, kind="plan", fields={"/plan/task": ("t", "position", "segment")})
    meta = f.snake
    try:
        t = finite_column(f, "/plan/task", "t", limit=MAX_TIME_S)
        order = np.argsort(t, kind="stable")
        pos = finite_column(f, "/plan/task", "position", 3)[order]
        seg = np.array(f.column("/plan/task", "segment"), dtype=np.int64)[order]
        if t.size == 0:
            raise TrialFormatError(f"{f.path}: /plan/task is empty")
        wp = _info_and_waypoints(f)[1] if "waypoints" in meta else pos[[0, -1]]
    except (KeyError, ValueError, TypeError, OverflowError) as exc:
        raise TrialFormatError(f"{f.path}: a /plan/task message lacks t, position [3] or segment ({exc})") from None
    if t.size == 0:
        raise TrialFormatError(f"{f.path}: /plan/task is empty")
    return PlanTrack(t=t[order], position=pos, segment=seg, waypoints=wp,
                     lead_in=meta.get("lead_in", "false") == "true", metadata=dict(meta))


def as_planned(profile: Profile, meta: dict[str, str], where: Path) -> Profile:
    """The attached profile as the model the trial was planned with.

    A trial records joint 1's proximal hole offset in its metadata (:data:`FIRST_OFFSET_KEY`). A
    trial without it was planned before that offset was a profile key of its own, when joint 1's
    holes sat d₁ below it like every other joint's: its attached profile (which cannot have the
    key) is read with that model, not with today's default for an absent key (the flange, b).
    """
    g = profile.robot.geometry
    if FIRST_OFFSET_KEY not in meta:
        geometry = replace(g, first_proximal_hole_offset=None)
        return replace(profile, robot=replace(profile.robot, geometry=geometry))
    try:
        recorded = float(meta[FIRST_OFFSET_KEY])
    except ValueError:
        raise TrialFormatError(f"{where}: metadata snake.{FIRST_OFFSET_KEY} is not a number: "
                               f"{meta[FIRST_OFFSET_KEY]!r}") from None
    if recorded != float(g.proximal_offsets[0]):
        raise TrialFormatError(f"{where}: metadata snake.{FIRST_OFFSET_KEY} = {recorded:g} mm disagrees with the "
                               f"attached profile ({float(g.proximal_offsets[0]):g} mm)")
    return profile


def _text(f: McapFile, name: str) -> str:
    """An attachment as UTF-8 text (a :class:`TrialFormatError` if it is not)."""
    try:
        return f.attachments[name].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrialFormatError(f"{f.path}: attachment {name} is not UTF-8 text (byte {exc.start}); "
                               f"the trial is damaged") from None


def _info_and_waypoints(f: McapFile) -> tuple[dict, np.ndarray]:
    """The ``info`` (a JSON object) and ``waypoints`` ((k, 3) finite mm) metadata of a plan."""
    meta = f.snake
    try:
        info = json.loads(meta.get("info", "{}"))
        wp = json.loads(meta["waypoints"]) if "waypoints" in meta else []
        if not isinstance(info, dict):
            raise ValueError("info is not a JSON object")
        if not isinstance(wp, list):
            raise ValueError("waypoints is not a list")
        with np.errstate(all="ignore"):
            waypoints = np.array(wp, dtype=float).reshape(-1, 3) if wp else np.empty((0, 3))
        if not np.isfinite(waypoints).all():
            raise ValueError("a waypoint is not finite")
        if "waypoints" in meta and len(waypoints) < 2:
            raise ValueError(f"{len(waypoints)} waypoints; a path has at least 2")
    except (ValueError, TypeError) as exc:
        raise TrialFormatError(f"{f.path}: metadata snake.info must be a JSON object and snake.waypoints a list of "
                               f"[x, y, z] mm ({quote(str(exc), 120)})") from None
    return info, waypoints


def _plan_from(f: McapFile) -> LoadedPlan:
    meta = f.snake
    for key in ("method", "control_period_s", "profile_name", "path_name", "limits"):
        if key not in meta:
            raise TrialFormatError(f"{f.path}: metadata snake.{key} is missing")
    if "profile.yaml" not in f.attachments or "path.csv" not in f.attachments:
        raise TrialFormatError(f"{f.path}: attachments profile.yaml and path.csv are required")
    profile = as_planned(parse_profile(_text(f, "profile.yaml"), source=f"{f.path}:profile.yaml"), meta, f.path)
    cols = {tp: {name: f.column(tp, name) for name in names} for tp, names in PLAN_FIELDS.items()}
    for tp, names in PLAN_FIELDS.items():  # a field a message lacks (null in JSON): named, not a wrong grid
        for name in names:
            if name != "ik_residual_mm" and None in cols[tp][name]:
                k = cols[tp][name].index(None)
                raise TrialFormatError(f"{f.path}: {tp} message {k + 1} lacks {name} (or it is null)")
    N = len(cols["/plan/task"]["t"])
    counts = [len(cols[tp]["t"]) for tp in PLAN_TOPICS]
    if len(set(counts)) != 1 or N == 0:
        raise TrialFormatError(f"{f.path}: /plan/* topics must have the same number of samples (got "
                               f"{', '.join(map(str, counts))})")
    try:
        def col(tp, key, dtype=float):
            c = cols[tp]
            return np.array(c[key], dtype=dtype)[orders[tp]]

        orders = {tp: np.argsort(np.array(cols[tp]["t"], dtype=float), kind="stable") for tp in PLAN_TOPICS}
        t = col("/plan/task", "t")
        if not np.all(np.abs(t) <= MAX_TIME_S):  # NaN too
            k = int(np.argmax(~(np.abs(t) <= MAX_TIME_S)))
            raise TrialFormatError(f"{f.path}: /plan/task sample {k}: t {t[k]:g} s is not a time within ±{MAX_TIME_S:g} s; "
                                   f"the trial is damaged")
        for name in PLAN_TOPICS[1:]:
            if not np.array_equal(col(name, "t"), t):
                raise TrialFormatError(f"{f.path}: {name} is not on the /plan/task time grid")
        info, waypoints = _info_and_waypoints(f)
        res = [0.0 if r is None else r for r in cols["/plan/task"]["ik_residual_mm"]]
        cols["/plan/task"]["ik_residual_mm"] = res
        task, joints, cables, motors = PLAN_TOPICS
        plan = Plan(
            method=meta["method"], control_period=float(meta["control_period_s"]), t=t,
            position=col(task, "position"), velocity=col(task, "velocity"), acceleration=col(task, "acceleration"),
            orientation=col(task, "orientation"), segment=col(task, "segment", np.int64),
            lead_in=bool(meta.get("lead_in", "false") == "true"),
            joint_angle=col(joints, "angle"), joint_velocity=col(joints, "velocity"),
            cable_length=col(cables, "length"), cable_change=col(cables, "change"), cable_velocity=col(cables, "velocity"),
            motor_position=col(motors, "position", np.int64), motor_velocity=col(motors, "velocity", np.int64),
            segment_ms=col(motors, "segment_ms", np.int64), nodes=np.array(cols[motors]["node"][0], dtype=np.int64),
            waypoints=waypoints, ik_residual=col(task, "ik_residual_mm"), info=info,
        )
    except (KeyError, ValueError, TypeError, OverflowError) as exc:
        raise TrialFormatError(f"{f.path}: a /plan message lacks a field or has the wrong shape: {exc}") from None
    n = profile.robot.geometry.sections
    if plan.joint_angle.shape != (N, 2 * n) or plan.motor_position.shape != (N, 3 * n):
        raise TrialFormatError(f"{f.path}: array sizes do not match the attached profile ({n} sections)")
    from snakecli.core.lower_level import PVT_POSITION_RANGE, PVT_VELOCITY_RANGE

    for name, a, (lo, hi), key in (("position", plan.motor_position, PVT_POSITION_RANGE, "INT32"),
                                   ("velocity", plan.motor_velocity, PVT_VELOCITY_RANGE, "INT24")):
        bad = (a < lo) | (a > hi)
        if bad.any():  # no planner writes it: a damaged or foreign file, not a trial to play or stream
            k, j = (int(x[0]) for x in np.nonzero(bad))
            raise TrialFormatError(f"{f.path}: /plan/motors sample {k}, node {int(plan.nodes[j])}: {name} {int(a[k, j])} "
                                   f"does not fit the PVT record's {key} ({lo:,}..{hi:,}); the trial is damaged")
    return LoadedPlan(plan=plan, profile=profile, path_text=_text(f, "path.csv"), path=f.path,
                      metadata=dict(meta))
