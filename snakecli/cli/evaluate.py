"""`snake evaluate`: accuracy (recorded vs desired path) and repeatability (trial vs trial) by
RMSE and VVE, as a rich table, ``--json`` (schema ``snake.evaluate/1``: README, "Measure and evaluate"),
``--csv`` per-point errors and ``--plot`` PNGs.

parse → :func:`evaluate_accuracy_files` / :func:`evaluate_repeatability_files` (load files, call
:mod:`snakecli.core.evaluation`) → render. Everything is computed before anything is written, so
bad input leaves no half-written output.
"""

from __future__ import annotations

import glob
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from snakecli.errors import EvaluationError, InputError

SCHEMA = "snake.evaluate/1"


def expand(paths: list[str]) -> list[Path]:
    """Files from arguments, expanding globs the shell left alone; sorted within each glob."""
    out: list[Path] = []
    for p in paths:
        if any(ch in p for ch in "*?[") and not Path(p).exists():
            hits = sorted(glob.glob(p))
            if not hits:
                raise InputError(f"{p}: no file matches")
            out.extend(Path(h) for h in hits)
        else:
            out.append(Path(p))
    return out


def labels_for(paths: list[Path]) -> dict[Path, str]:
    """A short, distinct label per file (used in tables, CSV rows and figure names): the stem,
    or ``parent_stem`` when two files share a stem (``day1/rec.mcap``, ``day2/rec.mcap``), with
    ``-2``, ``-3`` … appended if that is still not enough."""
    uniq = list(dict.fromkeys(paths))
    stems = [p.stem for p in uniq]
    out: dict[Path, str] = {}
    taken: set[str] = set()
    for p, stem in zip(uniq, stems):
        label = stem if stems.count(stem) == 1 else f"{p.parent.name or '.'}_{stem}"
        base, k = label, 2
        while label in taken:
            label, k = f"{base}-{k}", k + 1
        taken.add(label)
        out[p] = label
    return out


def pair(items: list[Path], refs: list[Path], what: str) -> list[Path]:
    """One reference per item: as many as items (in order), or one for all."""
    if len(refs) == 1:
        return refs * len(items)
    if len(refs) == len(items):
        return refs
    raise InputError(f"give one {what} for all recordings or one per recording "
                     f"({len(items)} recordings, {len(refs)} {what}s)")


@dataclass
class AccuracyRow:
    label: str
    recording: Path
    trial: Path
    measurement: Any
    result: Any
    reference: Any
    frame: Any = None  # the known TrackerFrame used (--frame), or None

    def frame_text(self) -> str:
        """Which frame the errors are in: the known frame given, the registration, or none."""
        if self.frame is not None:
            return self.frame.describe()
        return "registered onto the desired path (rigid best fit)" if self.result.registered else \
            "as recorded (--no-register: taken as the robot frame)"


@dataclass
class RepeatRow:
    label: str
    recording: Path
    reference: Path
    measurement: Any
    ref_measurement: Any
    result: Any
    recording_label: str = ""
    reference_label: str = ""
    robot_from_tracker: Any = None  # the reference registered to its trial (figures in the path's frame)
    path: Any = None  # that trial's desired path (M, 3) mm


def trial_of(measurement) -> Any:
    """The :class:`~snakecli.io.lineage.TrialRef` a recording names (README, "Trial format", "Lineage")."""
    from snakecli.io import lineage

    return lineage.in_file(measurement.path, measurement.snake, fallback=measurement.meta)


def pair_trials(measurements: list[Any], given: list[Path] | None, *, force: bool) -> tuple[list[Path], list[str]]:
    """The trial of each recording: found by itself from the recording's lineage, or the ``--trial``
    given (one for all or one each), which must be the recording's own trial unless ``force``.
    Returns the trials and the warnings to print (forced pairings)."""
    from snakecli.io import lineage

    if not given:
        return [lineage.find_trial(trial_of(m), m.path)[0] for m in measurements], []
    trials = pair(measurements, list(given), "--trial")
    warnings = [w for m, tr in zip(measurements, trials)
                if (w := lineage.check_pairing(m.path, trial_of(m), tr, force=force)) is not None]
    return trials, warnings


def check_same_trial(measurements: list[Any], references: list[Any], *, force: bool) -> list[str]:
    """Repeatability compares repetitions of one trial: refuse a pair whose recordings name
    different trials (one line naming both) unless ``force`` (then a warning each)."""
    from snakecli.io import lineage

    warnings = []
    for m, r in zip(measurements, references):
        a, b = trial_of(m), trial_of(r)
        if a.known and b.known and not lineage.matches(a, lineage.TrialRef(b.trial_id, b.sha256)):
            text = f"{m.path} was recorded from trial {a.describe()}, its reference {r.path} from {b.describe()}"
            if not force:
                raise InputError(f"{text}; pair repetitions of one trial, or --force to compare them anyway")
            warnings.append(f"{text}; compared anyway (--force)")
    return warnings


def evaluate_accuracy_files(measurements: list[Any], trials: list[Path], *, register: bool = True,
                            time_offset: float | None = None, align: str = "fit", frame: Any = None) -> list[AccuracyRow]:
    """Accuracy of each recording against its trial: registered onto the desired path (default),
    as recorded (``register`` False), or through a known ``frame`` (a
    :class:`~snakecli.io.frame.TrackerFrame`: no rigid best fit)."""
    from snakecli.core.evaluation import evaluate_accuracy
    from snakecli.io.measurement import load_reference

    refs: dict[Path, Any] = {}
    labels = labels_for([m.path for m in measurements])
    rows = []
    for m, tr in zip(measurements, trials):
        rec = m.path
        if tr not in refs:
            refs[tr] = load_reference(tr)
        ok = m.ok
        try:
            res = evaluate_accuracy(m.t[ok], m.position[ok], refs[tr], register_frames=register and frame is None,
                                    time_offset_s=time_offset, align=align, dropped=m.dropped,
                                    frame=None if frame is None else frame.robot_from_tracker)
        except EvaluationError as exc:
            raise EvaluationError(f"{rec} against {tr}: {exc}") from None
        rows.append(AccuracyRow(labels[rec], rec, tr, m, res, refs[tr], frame))
    return rows


def read_measurements(paths: list[Path]) -> dict[Path, Any]:
    """Each distinct recording read once."""
    from snakecli.io.measurement import read_measurement

    return {p: read_measurement(p) for p in dict.fromkeys(paths)}


def evaluate_repeatability_files(measurements: list[Any], references: list[Any], *, match: str = "time",
                                 register: bool = False, realign: bool = False) -> list[RepeatRow]:
    """Trials vs references. Recordings aligned to their trials at import are matched on the
    trials' clocks; others (or all, with ``realign``) by estimating the shift between them."""
    from snakecli.core.evaluation import compare_trials

    labels = labels_for([x.path for x in list(references) + list(measurements)])
    rows = []
    for m, r in zip(measurements, references):
        rec, ref = m.path, r.path
        aligned = all(x.meta.get("time_alignment", "none") != "none" for x in (m, r))
        try:
            res = compare_trials(m.t[m.ok], m.position[m.ok], r.t[r.ok], r.position[r.ok], match=match,
                                 register_frames=register, dropped=m.dropped + r.dropped,
                                 shift_s=0.0 if aligned and not realign else None)
        except EvaluationError as exc:
            raise EvaluationError(f"{rec} against reference {ref}: {exc}") from None
        rows.append(RepeatRow(f"{labels[ref]}&{labels[rec]}", rec, ref, m, r, res,
                              recording_label=labels[rec], reference_label=labels[ref]))
    return rows


def attach_path_frames(rows: list[RepeatRow]) -> None:
    """Give each row its reference's frame in the robot's: the reference recording registered to
    its own trial (found from its lineage), so the figures show the path in its own frame. A
    reference whose trial cannot be found or registered keeps the tracker frame (None)."""
    from snakecli.core.evaluation import evaluate_accuracy
    from snakecli.io import lineage
    from snakecli.io.measurement import load_reference

    frames: dict[Path, Any] = {}
    for r in rows:
        if r.reference not in frames:
            m = r.ref_measurement
            try:
                trial, _ = lineage.find_trial(trial_of(m), m.path)
                ref = load_reference(trial)
                res = evaluate_accuracy(m.t[m.ok], m.position[m.ok], ref, dropped=m.dropped)
                frames[r.reference] = (res.transform, ref.waypoints)
            except InputError:  # EvaluationError is one too
                frames[r.reference] = (None, None)
        r.robot_from_tracker, r.path = frames[r.reference]


# -- JSON (the stable schema) ----------------------------------------------------------------
def _transform_json(tr) -> dict[str, Any]:
    return {"rotation": tr.rotation.tolist(), "translation_mm": tr.translation.tolist(),
            "quaternion_xyzw": tr.quaternion_xyzw().tolist()}


def _frame_json(r: AccuracyRow) -> dict[str, Any]:
    """Which frame the errors are in: ``kind`` ``registered`` (a rigid best fit per recording),
    ``calibration`` (a calibrated profile's tracker frame), ``file`` (a frame file) or ``none``
    (--no-register); ``file`` and ``recording`` (the calibration recording) for a known frame."""
    if r.frame is not None:
        return {"kind": r.frame.kind, "file": r.frame.file, "recording": r.frame.recording or None,
                "description": r.frame_text()}
    return {"kind": "registered" if r.result.registered else "none", "file": None, "recording": None,
            "description": r.frame_text()}


def iteration_of(trial: Path, cache: dict[Path, tuple[int, str]] | None = None) -> tuple[int, str]:
    """(learning iteration, lineage) of a plan trial: ``snake plan --correct`` writes both
    (``correction_iteration``, ``correction_lineage``: the trial id of iteration 0); a trial planned
    without --correct is iteration 0 of its own lineage (its trial id)."""
    if cache is not None and trial in cache:
        return cache[trial]
    from snakecli.io.mcapfile import open_mcap

    meta = open_mcap(trial, kind="plan", fields={"/plan/task": ("t",)}).snake
    try:
        it = int(meta.get("correction_iteration", "0"))
    except ValueError:
        it = 0
    out = (it, meta.get("correction_lineage", meta.get("trial_id", str(trial))))
    if cache is not None:
        cache[trial] = out
    return out


def accuracy_json(rows: list[AccuracyRow]) -> dict[str, Any]:
    trials = []
    lineage_cache: dict[Path, tuple[int, str]] = {}
    for r in rows:
        res = r.result
        ok = int(r.measurement.ok.sum())
        oop = res.stats("out_of_plane").as_dict()
        oop["signed_mean_mm"] = float(res.out_of_plane.mean())
        trials.append({
            "label": r.label, "recording": str(r.recording), "trial": str(r.trial),
            "registered": res.registered,
            "frame": _frame_json(r),
            "robot_from_tracker": _transform_json(res.transform),
            "time_offset_s": res.time_offset_s,
            "points": {"total": int(r.measurement.t.size + max(r.measurement.dropped - int((~r.measurement.ok).sum()), 0)),
                       "good": ok, "used": int(res.contour.size), "excluded": res.excluded, "dropped": res.dropped},
            "contour_error": res.stats("contour").as_dict(),
            "in_plane_error": res.stats("in_plane").as_dict(),
            "out_of_plane_error": oop,
            "tracking_error": res.stats("tracking").as_dict(),
            "per_axis_mm": res.per_axis(),
            "symmetry_candidates": [] if res.registration is None else [
                {"label": c.label, "contour_rms_mm": c.contour_rms_mm, "timing_rms_mm": c.timing_rms_mm}
                for c in res.registration.candidates],
            "iteration": (it := iteration_of(r.trial, lineage_cache))[0], "lineage": it[1],
        })
    return {"schema": SCHEMA, "mode": "accuracy", "trials": trials}


def repeatability_json(rows: list[RepeatRow], match: str) -> dict[str, Any]:
    trials = []
    for r in rows:
        res = r.result
        per_axis = {n: {"mean_mm": float(res.vector[:, k].mean()),
                        "rmse_mm": float((res.vector[:, k] ** 2).mean() ** 0.5),
                        "max_abs_mm": float(abs(res.vector[:, k]).max())} for k, n in enumerate("xyz")}
        trials.append({
            "label": r.label, "recording": str(r.recording), "reference": str(r.reference),
            "match": res.match, "registered": res.registered, "shift_s": res.shift_s,
            "reference_from_recording": _transform_json(res.transform),
            "points": {"good": int(r.measurement.ok.sum()), "used": int(res.error.size),
                       "unmatched": res.unmatched, "dropped": res.dropped},
            "error": res.stats().as_dict(),
            "per_axis_mm": per_axis,
        })
    return {"schema": SCHEMA, "mode": "repeatability", "match": match, "trials": trials}


# -- CSV -------------------------------------------------------------------------------------
ACCURACY_CSV = ("recording", "index", "t_s", "x_mm", "y_mm", "z_mm", "contour_mm", "in_plane_mm", "out_of_plane_mm",
                "tracking_mm", "ex_mm", "ey_mm", "ez_mm", "path_arc_mm")
REPEATABILITY_CSV = ("recording", "reference", "index", "t_s", "error_mm", "dx_mm", "dy_mm", "dz_mm")


def csv_kind(repeatability: bool):
    """The per-point CSV as an output kind (recognised by its header line)."""
    from snakecli.io.files import OutputKind

    return OutputKind("per-point error CSV", header=",".join(REPEATABILITY_CSV if repeatability else ACCURACY_CSV))


def accuracy_csv(rows: list[AccuracyRow]) -> str:
    from snakecli.io.csvtext import format_rows

    header = list(ACCURACY_CSV)
    out = []
    for r in rows:
        res = r.result
        for k in range(res.contour.size):
            q, e = res.position[k], res.error_vector[k]
            values = (res.t[k], *q, res.contour[k], res.in_plane[k], res.out_of_plane[k], res.tracking[k], *e,
                      res.path_arc[k])
            out.append([r.label, int(res.index[k]), *(f"{v:.6f}" for v in values)])
    return format_rows(header, out)


def repeatability_csv(rows: list[RepeatRow]) -> str:
    from snakecli.io.csvtext import format_rows

    header = list(REPEATABILITY_CSV)
    out = []
    for r in rows:
        res = r.result
        for k in range(res.error.size):
            values = (res.t[k], res.error[k], *res.vector[k])
            out.append([r.recording_label, r.reference_label, int(res.index[k]), *(f"{v:.6f}" for v in values)])
    return format_rows(header, out)


# -- table -----------------------------------------------------------------------------------
def _f(x: float) -> str:
    from snakecli.cli.common import significant

    return significant(x)


def render_table(doc: dict[str, Any]) -> None:
    from rich.table import Table

    from snakecli.cli.common import print_table

    if doc["mode"] == "accuracy":
        frames = list(dict.fromkeys(t["frame"]["description"] for t in doc["trials"]))
        tab = Table(title="Accuracy: contour error to the desired path (mm; VVE mm²)",
                    caption="in/out: RMSE of the in-plane and out-of-plane parts; track: RMSE of the "
                            "time-based tracking error ‖p(t) − r(t)‖ after time alignment; robot frame: "
                            + "; ".join(frames))
        for c in ("trial", "n", "RMSE", "VVE", "mean", "std", "median", "max", "in", "out", "track", "dropped"):
            tab.add_column(c, justify="left" if c == "trial" else "right")
        for t in doc["trials"]:
            s = t["contour_error"]
            tab.add_row(t["label"], str(s["n"]), _f(s["rmse_mm"]), _f(s["vve_mm2"]), _f(s["mean_mm"]), _f(s["std_mm"]),
                        _f(s["median_mm"]), _f(s["max_mm"]), _f(t["in_plane_error"]["rmse_mm"]),
                        _f(t["out_of_plane_error"]["rmse_mm"]), _f(t["tracking_error"]["rmse_mm"]), str(s["dropped"]))
    else:
        tab = Table(title=f"Repeatability: trial vs reference at corresponding points, by {doc['match']} (mm; VVE mm²)")
        for c in ("trials", "n", "RMSE", "VVE", "mean", "std", "median", "max", "unmatched", "dropped"):
            tab.add_column(c, justify="left" if c == "trials" else "right")
        for t in doc["trials"]:
            s = t["error"]
            tab.add_row(t["label"], str(s["n"]), _f(s["rmse_mm"]), _f(s["vve_mm2"]), _f(s["mean_mm"]), _f(s["std_mm"]),
                        _f(s["median_mm"]), _f(s["max_mm"]), str(t["points"]["unmatched"]), str(s["dropped"]))
    print_table(tab)
    if doc["mode"] == "accuracy":
        render_iterations(doc)


def render_iterations(doc: dict[str, Any]) -> None:
    """The learning iterations side by side: one row per lineage (the trials made from one first
    trial by ``snake plan --correct``), one column per iteration, the contour RMSE of each
    recording (several recordings of one iteration: each, comma-separated). Shown when a
    lineage has more than one iteration among the recordings."""
    from rich.table import Table

    from snakecli.cli.common import print_table

    groups: dict[str, dict[int, list[dict[str, Any]]]] = {}
    for t in doc["trials"]:
        groups.setdefault(t.get("lineage", ""), {}).setdefault(int(t.get("iteration", 0)), []).append(t)
    shown = {k: g for k, g in groups.items() if len(g) > 1}
    if not shown:
        return
    last = max(max(g) for g in shown.values())
    tab = Table(title="Learning iterations (snake plan --correct): contour RMSE, mm (recording)")
    tab.add_column("lineage (first trial)", justify="left")
    for i in range(last + 1):
        tab.add_column(f"iteration {i}", justify="right")
    tab.add_column("last / first", justify="right")
    for lin, g in shown.items():
        cells = []
        for i in range(last + 1):
            ts = g.get(i, [])
            cells.append(", ".join(f"{_f(t['contour_error']['rmse_mm'])} ({t['label']})" for t in ts) or "—")
        first, final = g[min(g)][0]["contour_error"]["rmse_mm"], g[max(g)][0]["contour_error"]["rmse_mm"]
        tab.add_row(lin[:8], *cells, f"{final / first:.1%}" if first > 0 else "—")
    print_table(tab)


def _write_text_atomic(path: Path, text: str) -> None:
    from snakecli.io.files import atomic_write_text

    atomic_write_text(path, text)


def register(app: typer.Typer) -> None:
    @app.command("evaluate")
    def evaluate_cmd(
        recordings: Annotated[list[str], typer.Argument(help="Measurement files (.mcap); globs allowed.")],
        trial: Annotated[Optional[list[Path]], typer.Option("--trial", help="Plan trial(s): one for all recordings or one each (default: each recording's own trial, found by its stored path).")] = None,
        no_register: Annotated[bool, typer.Option("--no-register", help="Accuracy: the recording is in the robot frame already.")] = False,
        frame: Annotated[Optional[Path], typer.Option("--frame", help="Accuracy in the robot frame through this known tracker-to-robot frame instead of a rigid best fit per recording: a calibrated profile (its calibration.tracker_frames, from snake calibrate fit) or a frame file (robot_from_tracker: rotation, translation_mm).")] = None,
        repeatability: Annotated[bool, typer.Option("--repeatability", help="Compare trials with reference trials instead of the desired path.")] = False,
        reference: Annotated[Optional[list[str]], typer.Option("--reference", help="Reference recording(s) for --repeatability: one for all or one each (default: the first recording).")] = None,
        match: Annotated[str, typer.Option("--match", help="Repeatability correspondence: time (since motion start) or arclength.")] = "time",
        register_trials: Annotated[bool, typer.Option("--register", help="Repeatability: rigidly register each trial onto its reference first.")] = False,
        realign: Annotated[bool, typer.Option("--realign", help="Repeatability by time: estimate the shift between recordings even when both are aligned to their trials.")] = False,
        time_offset: Annotated[Optional[float], typer.Option("--time-offset", help="Accuracy: fixed offset (s) of the recording's t to the trial (default: estimated).")] = None,
        align: Annotated[str, typer.Option("--align", help="Accuracy: time alignment, fit (speed profile) or onset.")] = "fit",
        as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON (schema snake.evaluate/1) instead of a table.")] = False,
        csv: Annotated[Optional[Path], typer.Option("--csv", help="Write per-point errors to this CSV file.")] = None,
        plot: Annotated[Optional[Path], typer.Option("--plot", help="Write PNG figures into this directory.")] = None,
        force: Annotated[bool, typer.Option("--force", help="Evaluate a recording against a --trial (or reference) of another trial, with a warning; replace a --csv file of another kind.")] = False,
    ) -> None:
        """Accuracy (default) or repeatability (--repeatability) of recordings, by RMSE and VVE."""
        from snakecli.cli.common import claim, warn

        if match not in ("time", "arclength"):
            raise InputError(f"--match {match!r}: allowed: time, arclength")
        if align not in ("fit", "onset"):
            raise InputError(f"--align {align!r}: allowed: fit, onset")
        known = None
        if frame is not None:
            if repeatability:
                raise InputError("--frame applies to accuracy; --repeatability compares recordings in the tracker's frame")
            if no_register:
                raise InputError("--frame and --no-register exclude each other: --frame maps the recording by a known "
                                 "frame, --no-register takes it as in the robot frame already")
            from snakecli.io.frame import read_frame

            known = read_frame(frame)
        recs = expand(recordings)
        if not recs:
            raise InputError("no recordings given")
        for p in recs:
            if not p.is_file():
                raise InputError(f"{p}: no such file")
        if repeatability:
            if reference:
                refs = pair(recs, expand(reference), "reference")
            else:
                if len(recs) < 2:
                    raise InputError("--repeatability needs a --reference or at least two recordings (the first is the reference)")
                refs, recs = [recs[0]] * (len(recs) - 1), recs[1:]
            loaded = read_measurements(recs + refs)
            ms, rs = [loaded[p] for p in recs], [loaded[p] for p in refs]
            warnings = check_same_trial(ms, rs, force=force)
            rows = evaluate_repeatability_files(ms, rs, match=match, register=register_trials, realign=realign)
            doc = repeatability_json(rows, match)
            csv_text = repeatability_csv(rows) if csv else None
        else:
            loaded = read_measurements(recs)
            ms = [loaded[p] for p in recs]
            trials, warnings = pair_trials(ms, trial, force=force)
            rows = evaluate_accuracy_files(ms, trials, register=not no_register, time_offset=time_offset, align=align,
                                           frame=known)
            doc = accuracy_json(rows)
            csv_text = accuracy_csv(rows) if csv else None
        for w in warnings:
            warn(w)
        if csv is not None:  # its place before any figure is written: a refusal writes nothing
            csv = claim(csv, csv_kind(repeatability), force=force)
        figures: list[Path] = []
        if plot is not None:
            from snakecli.cli import plots_eval

            if repeatability:
                attach_path_frames(rows)
            figures = (plots_eval.repeatability_figures(rows, plot) if repeatability
                       else plots_eval.accuracy_figures(rows, plot))
        if csv is not None and csv_text is not None:
            _write_text_atomic(csv, csv_text)
        if as_json:
            typer.echo(json.dumps(doc, indent=2))
        else:
            render_table(doc)
            if csv is not None:
                typer.echo(f"per-point errors: {csv}")
            if figures:
                typer.echo(f"figures: {', '.join(str(f) for f in figures)}")
