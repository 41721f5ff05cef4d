"""``snake plan PATH.csv``: plan a path and write a trial file.

parse → :func:`snakecli.core.two_level.plan_two_level` (or the iterative baseline) → render.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer


class Method(str, Enum):
    two_level = "two-level"
    iterative = "iterative"


class LeadIn(str, Enum):
    curved = "curved"
    straight = "straight"


class Velocity(str, Enum):
    euler = "euler"
    centred = "centred"


def register(app: typer.Typer) -> None:
    @app.command("plan")
    def plan_cmd(
        path: Annotated[Path, typer.Argument(help="Path CSV: header x,y,z in mm (+ optional qx,qy,qz,qw).", show_default=False)],
        profile: Annotated[Optional[str], typer.Option("--profile", "-p", help="Robot profile: a YAML file or a bundled name.", show_default="snake24")] = None,
        output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Trial file to write.", show_default="next to PATH, PATH.plan.mcap")] = None,
        method: Annotated[Method, typer.Option("--method", "-m", help="two-level (the paper's method) or iterative (the baseline).")] = Method.two_level,
        tolerance: Annotated[Optional[float], typer.Option("--tolerance", help="Iterative method: position tolerance SP, mm.", show_default="0.6")] = None,
        control_period: Annotated[Optional[float], typer.Option("--control-period", help="Control period / PVT segment time T, s (whole ms).", show_default="profile")] = None,
        v_max: Annotated[Optional[float], typer.Option("--v-max", help="Tip speed limit, mm/s.", show_default="profile")] = None,
        a_max: Annotated[Optional[float], typer.Option("--a-max", help="Tip acceleration limit, mm/s².", show_default="profile")] = None,
        j_max: Annotated[Optional[float], typer.Option("--j-max", help="Tip jerk limit, mm/s³.", show_default="profile")] = None,
        json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")] = False,
        no_tf: Annotated[bool, typer.Option("--no-tf", help="Leave out the /tf topic for Foxglove (smaller file).")] = False,
        tf_rate: Annotated[float, typer.Option("--tf-rate", help="Rate of the /tf topic for Foxglove, Hz (at most one message per sample).")] = 20.0,
        lead_in: Annotated[LeadIn, typer.Option("--lead-in", help="Lead-in from the start pose, both methods: curved (out of a singular start pose) or straight (the chord).")] = LeadIn.curved,
        velocity: Annotated[Optional[Velocity], typer.Option("--velocity", help="Iterative method: PVT velocities of the records, euler (the paper's step 6) or centred.", show_default="euler")] = None,
        force: Annotated[bool, typer.Option("--force", help="Replace the -o file even if it holds another kind of file or a plan of another trial.")] = False,
        correct: Annotated[Optional[Path], typer.Option("--correct", help="Learn from this recording of the last trial of PATH (iterative learning control): shift the setpoints by -gain x its filtered error, on top of that trial's correction.")] = None,
        gain: Annotated[float, typer.Option("--gain", help="--correct: the learning gain, 0 < gain <= 1.")] = 0.5,
        frame: Annotated[Optional[Path], typer.Option("--frame", help="--correct: map the recording into the robot frame by this known tracker frame (a calibrated profile or a frame file, as evaluate --frame).", show_default="the profile's calibration frame, else registered")] = None,
        register: Annotated[bool, typer.Option("--register", help="--correct: register the recording onto the desired path (a rigid best fit) even when the profile has a calibration frame.")] = False,
    ) -> None:
        """Plan PATH with the two-level method (or the iterative baseline) and write a trial MCAP."""
        from snakecli.cli.common import check_claim, claim, default_output, print_json
        from snakecli.errors import InputError
        from snakecli.io.paths import read_path
        from snakecli.io.profile import load_profile, with_limits
        from snakecli.io.trial import write_plan

        prof = with_limits(load_profile(profile), v_max=v_max, a_max=a_max, j_max=j_max,
                           control_period=control_period)
        spec, text = read_path(path)
        if (tolerance is not None or velocity is not None) and method is not Method.iterative:
            raise InputError("--tolerance and --velocity apply to --method iterative only")
        if not (tf_rate > 0 and tf_rate <= 1e6):
            raise InputError(f"--tf-rate must be a rate in Hz > 0 (e.g. 20), got {tf_rate:g}")
        learning = None
        if correct is not None:
            from snakecli.cli.correct import prepare_correction

            if method is not Method.two_level:
                raise InputError("--correct plans with the two-level method only")
            learning = prepare_correction(correct, path, text, gain=gain, frame=_correction_frame(prof, frame, register))
        elif frame is not None or register:
            raise InputError("--frame and --register apply to --correct only (the frame of the recording it learns from)")
        suffix = ".plan.mcap" if method is Method.two_level else ".iterative.mcap"
        out = output or default_output(path, suffix)
        # before planning: do not make a user wait to learn the folder is wrong or the file not ours to replace
        from snakecli.io.files import PLAN

        check_claim(out, PLAN, default_suffix=None if output else suffix, force=force)
        if tolerance is not None and not tolerance > 0:
            raise InputError(f"--tolerance must be a distance in mm > 0 (e.g. 0.6), got {tolerance:g}")
        if prof.plant is not None and not prof.plant.ideal and method is not Method.two_level:
            from snakecli.cli.common import warn

            warn(f"{prof.name}: the iterative baseline does not compensate the profile's plant: block")
        plan = _run(method, prof.robot, spec, tolerance, quiet=json_out, lead_in=lead_in.value,
                    velocity=(velocity or Velocity.euler).value, plant=prof.plant,
                    correction=None if learning is None else learning.offsets_on, bounds=prof.bounds)
        from snakecli.core.plan import summarize
        from snakecli.io import lineage

        # a plan of another trial is not replaced: recordings name their trial (README, "Outputs")
        out = claim(out, PLAN, default_suffix=None if output else suffix, force=force,
                    same_run=lineage.of_trial(lineage.plan_trial_id(plan)))
        summary = summarize(plan)
        extra = {}
        if "compensation" in plan.info:
            summary["compensation"] = plan.info["compensation"]
        if learning is not None:
            plan.info["correction"].update(learning.record())
            summary["correction"] = {k: v for k, v in plan.info["correction"].items() if k != "offsets_mm"}
            extra = learning.metadata()
        from snakecli.cli.common import err_console

        if json_out or not err_console.is_terminal:
            write_plan(plan, prof, text, str(path), out, tf=not no_tf, tf_rate=tf_rate, extra_metadata=extra)
        else:
            with err_console.status(f"writing {out} ({plan.samples} samples)"):
                write_plan(plan, prof, text, str(path), out, tf=not no_tf, tf_rate=tf_rate, extra_metadata=extra)
        summary["output"] = str(out)
        summary["profile"] = prof.name
        if json_out:
            print_json(summary)
        else:
            _render(summary)


def _correction_frame(prof, frame: Path | None, register: bool):
    """The known tracker frame --correct maps the recording by: ``--frame``, else the profile's
    calibration frame (``calibration.tracker_frames``), else None (registered, as evaluate does by
    default). ``--register`` asks for the registration."""
    from snakecli.errors import InputError
    from snakecli.io.frame import calibration_frame, read_frame

    if frame is not None and register:
        raise InputError("--frame and --register exclude each other: a known frame, or a rigid best fit per recording")
    if register:
        return None
    if frame is not None:
        return read_frame(frame)
    if prof.calibration is None:
        return None
    return calibration_frame(prof.calibration, prof.source)


def _run(method: "Method", robot, spec, tolerance, *, quiet: bool, lead_in: str = "curved", velocity: str = "euler",
         plant=None, correction=None, bounds=None):
    from snakecli.cli.common import err_console

    def plan_with(progress_cb):
        if method is Method.two_level:
            from snakecli.core.two_level import plan_two_level

            return plan_two_level(robot, spec, progress=progress_cb, lead_in=lead_in, plant=plant, correction=correction,
                                  bounds=bounds)
        from snakecli.core.iterative import plan_iterative

        return plan_iterative(robot, spec, tolerance=0.6 if tolerance is None else tolerance, progress=progress_cb,
                              lead_in=lead_in, velocity=velocity, bounds=bounds)

    if quiet or not err_console.is_terminal:  # a bar only where a person watches
        return plan_with(None)
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("planning"), BarColumn(), TextColumn("{task.completed}/{task.total} samples"),
                  TimeRemainingColumn(), console=err_console, transient=True) as bar:
        task = bar.add_task("plan", total=None)

        def cb(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        return plan_with(cb)


def _runs(values: list[float]) -> str:
    """``[9.94, 3.19, 3.19, 3.19]`` → ``9.94, 3 × 3.19`` (durations to 0.01 s)."""
    out: list[str] = []
    i = 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and f"{values[j + 1]:.2f}" == f"{values[i]:.2f}":
            j += 1
        out.append(f"{values[i]:.2f}" if j == i else f"{j - i + 1} × {values[i]:.2f}")
        i = j + 1
    return ", ".join(out)


def _render(s: dict) -> None:
    from rich.table import Table

    from snakecli.cli.common import print_table

    t = Table(title=f"snake plan — {s['method']}, {s['profile']}", show_header=False, box=None, pad_edge=False)
    t.add_column(style="bold")
    t.add_column()
    segs = s["segment_durations_s"]
    rows = [
        ("output", s["output"]),
        ("duration", f"{s['duration_s']:.3f} s, {s['samples']} samples at T = {s['control_period_s'] * 1000:g} ms"),
        ("segments", f"{s['segments']}{' (segment 0 is the lead-in)' if s['lead_in'] else ''}: "
                     + _runs(segs) + " s" if segs else str(s["segments"])),
        ("peak tip speed", f"{s['peak_tip_speed_mm_s']:.3f} mm/s"),
        ("peak tip acceleration", f"{s['peak_tip_acceleration_mm_s2']:.3f} mm/s²"),
        ("peak joint angle / speed", f"{s['peak_joint_angle_deg']:.2f} deg / {s['peak_joint_speed_deg_s']:.3f} deg/s"),
        ("peak cable speed", f"{s['peak_cable_speed_mm_s']:.4f} mm/s"),
        ("peak motor speed / accel.", f"{s['peak_motor_speed_rpm']} rpm / {s['peak_motor_acceleration_rpm_s']:.0f} rpm/s"),
        ("worst IK residual" if s["method"] == "two-level" else "worst distance to the path",
         f"{s['worst_ik_residual_mm'] * 1000:.4f} µm"),
    ]
    if "tolerance_mm" in s:
        rows.append(("tolerance SP", f"{s['tolerance_mm']} mm"))
    if s["lead_in"] and "lead_in_kind" in s:
        rows.append(("lead-in", s["lead_in_kind"]))
    if "velocity_convention" in s:
        rows.append(("record velocities", s["velocity_convention"]))
    c = s.get("compensation")
    if c and c.get("peak_planned_tension_n") is not None:
        rows.append(("planned tension (plant)", f"{c['min_planned_tension_n']:.2f} … {c['peak_planned_tension_n']:.2f} N "
                     f"(min at sample {c['min_planned_tension_sample']} cable {c['min_planned_tension_cable']}, "
                     f"peak at sample {c['peak_planned_tension_sample']} cable {c['peak_planned_tension_cable']})"))
    elif c:
        rows.append(("compensation (plant)", "rigid cables: zero offsets only"))
    corr = s.get("correction")
    if corr:
        rows.append(("correction", f"iteration {corr['iteration']}, gain {corr['gain']:g}, offsets up to "
                     f"{corr['offset_max_mm']:.4f} mm; commanded tip peak {corr['commanded_peak_tip_speed_mm_s']:.3f} mm/s, "
                     f"{corr['commanded_peak_tip_acceleration_mm_s2']:.3f} mm/s²"))
        rows.append(("correction frame", f"the error in the robot frame: {corr.get('frame', '?')}"))
    for k, v in rows:
        t.add_row(k, v)
    print_table(t)
