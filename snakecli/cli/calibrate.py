"""``snake calibrate plan|fit``: a calibration trial, and the plant fitted to its recordings.

parse → :func:`snakecli.io.calibration.write_calibration_trial` /
:func:`~snakecli.io.calibration.calibrate_from_files` → render. See README, "snake calibrate".
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

#: the most poses of a calibration trial (choosing 100 takes ~7 s, 500 took 150 s; the README's trial has 40)
MAX_POSES = 100
#: the largest one-sided approach step, deg per joint (the poses stay within 70 % of the 20° limits)
MAX_APPROACH_DEG = 5.0

calibrate_app = typer.Typer(name="calibrate", help="Calibrate the physical plant: plan a calibration trial, fit its recordings.",
                            no_args_is_help=True)


@calibrate_app.command("plan")
def plan_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="Calibration trial to write (.mcap).")],
    profile: Annotated[Optional[str], typer.Option("--profile", "-p", help="Robot profile (its plant: block is the prior).", show_default="snake24")] = None,
    poses: Annotated[int, typer.Option("--poses", help="Number of static poses.")] = 40,
    hold: Annotated[float, typer.Option("--hold", help="Hold at each pose, s.")] = 2.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the candidate poses.")] = 0,
    v_max: Annotated[Optional[float], typer.Option("--v-max", help="Tip speed limit of the moves, mm/s.", show_default="profile")] = None,
    a_max: Annotated[Optional[float], typer.Option("--a-max", help="Tip acceleration limit, mm/s².", show_default="profile")] = None,
    j_max: Annotated[Optional[float], typer.Option("--j-max", help="Tip jerk limit, mm/s³.", show_default="profile")] = None,
    approach_deg: Annotated[float, typer.Option("--approach-deg", help="Approach every pose from one side: the last move into it is this many degrees per joint along one direction, so each cable's last motion (its friction state) is alike at every hold; 0: straight to each pose.")] = 0.0,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")] = False,
) -> None:
    """Write a plan trial that visits well-spread static poses and holds each."""
    from snakecli.cli.common import check_output, print_json
    from snakecli.errors import InputError
    from snakecli.io.calibration import write_calibration_trial
    from snakecli.io.profile import load_profile, with_limits

    if not 1 <= poses <= MAX_POSES:
        raise InputError(f"--poses must be 1..{MAX_POSES}, got {poses} (choosing them is quadratic in the count: "
                         f"{MAX_POSES} take some seconds)")
    if seed < 0:
        raise InputError(f"--seed {seed}: a seed is a whole number >= 0")
    if not 0.5 <= hold <= 60:
        raise InputError(f"--hold must be 0.5..60 s, got {hold:g}")
    if not 0 <= approach_deg <= MAX_APPROACH_DEG:
        raise InputError(f"--approach-deg must be 0..{MAX_APPROACH_DEG:g} degrees (the poses keep 30 % of the joint "
                         f"limits free), got {approach_deg:g}")
    prof = with_limits(load_profile(profile), v_max=v_max, a_max=a_max, j_max=j_max)
    check_output(output)
    s = write_calibration_trial(prof, output, poses=poses, hold_s=hold, seed=seed, approach_deg=approach_deg)
    if json_out:
        print_json(s)
    else:
        typer.echo(f"wrote {output}: {s['poses']} poses held {hold:g} s, {s['duration_s']:.1f} s "
                   f"({s['samples']} samples); identification Jacobian condition number {s['condition_number']:.3g}"
                   + (f"; every pose approached from one side ({s['approach']['consistent_cables']} of "
                      f"{s['approach']['cables']} cables end each approach moving the same way)" if "approach" in s else ""))


@calibrate_app.command("fit")
def fit_cmd(
    recordings: Annotated[list[Path], typer.Argument(help="Measurement files (.mcap) of the calibration trial.", show_default=False)],
    trial: Annotated[Path, typer.Option("--trial", help="The calibration trial (from snake calibrate plan).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Calibrated profile to write (.yaml).")],
    name: Annotated[Optional[str], typer.Option("--name", help="Name of the plant block.", show_default="calibrated DATE")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the calibration record as JSON on stdout.")] = False,
) -> None:
    """Fit the plant to the holds of RECORDING(s) and write the calibrated profile."""
    from snakecli.cli.common import check_output, print_json
    from snakecli.io.calibration import calibrate_from_files
    from snakecli.io.files import atomic_write_text

    check_output(output)
    text, record = calibrate_from_files(trial, [str(r) for r in recordings], name=name)
    atomic_write_text(output, text)
    record = {"output": str(output), **record}
    if json_out:
        print_json(record)
    else:
        _render(record)


def _render(r: dict) -> None:
    from rich.table import Table

    from snakecli.cli.common import console

    console.print(f"wrote {r['output']}: {r['holds_used']} holds, residual RMS {r['residual_rms_before_mm']:.4f} mm "
                  f"before → {r['residual_rms_after_mm']:.4f} mm after (χ²/dof {r['chi2_reduced']:.2f})")
    t = Table(title="calibrated parameters", box=None, pad_edge=False)
    for col in ("parameter", "value", "±1σ", "unit"):
        t.add_column(col, justify="left" if col == "parameter" else "right")
    for p in r["parameters"]:
        if p["name"].startswith("frame"):
            continue
        t.add_row(p["name"], f"{p['value']:.5g}", f"{p['sigma']:.2g}", p["unit"])
    console.print(t)
    for f in r.get("tracker_frames", []):
        t = f["tracker_from_robot"]
        srot = 1e3 * max(t["rotation_vector_sigma_rad"])
        console.print(f"tracker frame of {f['recording']}: written to calibration.tracker_frames (± {srot:.2g} mrad, "
                      f"± {max(t['translation_sigma_mm']):.2g} mm 1σ); snake evaluate --frame {r['output']} judges in it")
    if r.get("rigid_cables"):
        console.print("the data show no elasticity: the cables are written as rigid")
    for b in r["unobservable"]:
        from rich.markup import escape  # the parameter names are in [brackets], not markup

        console.print(f"not seen by the data (singular value {b['singular_value']:.2g}): {escape(b['combination'])}")


def register(app: typer.Typer) -> None:
    app.add_typer(calibrate_app, name="calibrate")
