"""``snake simulate TRIAL.mcap [TRIAL2.mcap ...]``: play trials through the robot model and compare them.

parse → :func:`snakecli.core.simulator.simulate` per trial (+ :func:`snakecli.core.comparison.compare`)
→ write simulation MCAPs (:mod:`snakecli.io.simulation`) → render tables / JSON, figures
(:mod:`snakecli.cli.plots_sim`). Every input is checked before anything is written; each output
file is written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

#: The paper's §IV figures, shown next to ours.
PAPER = {
    "motor_ratio": 0.176,  # max motor acceleration, two-level / iterative (34,000 vs < 6,000 deg/s²)
    "joint_iterative_deg_s2": 3.3,
    "joint_two_level_deg_s2": 0.7,
    "joint_reduction": 0.787,
}


#: what the simulation file records by default, ms: enough to look at (the summary is always computed at
#: the full --rate-ms; ``--record-ms 1`` writes full resolution, ~10× the file)
RECORD_MS = 10
#: the longest interpolation period, ms (an EPOS2 PVT segment lasts 1..255 ms)
MAX_RATE_MS = 255
#: the longest recording period of --record-ms and --extras-ms, ms (an hour; a longer one writes the ends only)
MAX_RECORD_MS = 3_600_000



#: The most via-point errors a table cell lists one by one (a calibration trial has one a pose).
VIA_CELL_MAX = 8


def _via_cell(errors: list[float]) -> str:
    """The via-point errors for a table cell: each one for a short path, else their count, RMS and peak
    (``--json`` has every one)."""
    if len(errors) <= VIA_CELL_MAX:
        return ", ".join(f"{e:.3g}" for e in errors) + " mm"
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    return f"{len(errors)} points: RMS {rms:.3g}, peak {max(errors):.3g} mm"


def parse_sections(text: str) -> tuple[int, ...]:
    """``"2,5"`` → (2, 5); raises InputError on anything else."""
    from snakecli.errors import InputError

    try:
        out = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise InputError(f"--sections: expected section numbers like 2,5, got {text!r}") from None
    if not out:
        raise InputError("--sections: give at least one section number, e.g. 2,5")
    return out


def default_sim_output(trial: Path) -> Path:
    """``square.plan.mcap`` → ``square.plan.sim.mcap`` (next to the trial)."""
    name = trial.name[:-5] if trial.name.endswith(".mcap") else trial.name
    return trial.with_name(f"{name}.sim.mcap")


def register(app: typer.Typer) -> None:
    @app.command("simulate")
    def simulate_cmd(
        trials: Annotated[list[Path], typer.Argument(help="Plan trial files (.mcap) from `snake plan`.", show_default=False)],
        plot: Annotated[Optional[Path], typer.Option("--plot", help="Write PNG figures into this folder.")] = None,
        sections: Annotated[str, typer.Option("--sections", help="Sections (1-based) whose motors, joints and cables are plotted and compared.")] = "2,5",
        output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Simulation file to write (one trial only).", show_default="TRIAL.sim.mcap next to each trial")] = None,
        json_out: Annotated[bool, typer.Option("--json", help="Print the figures as JSON on stdout.")] = False,
        rate_ms: Annotated[int, typer.Option("--rate-ms", help="Interpolation period of the drive, ms (EPOS2: 1).")] = 1,
        record_ms: Annotated[Optional[int], typer.Option("--record-ms", help="Write /sim/tip and /sim/motors every this many ms (a multiple of --rate-ms); 1 for full resolution.", show_default="10, or the multiple of --rate-ms nearest to it")] = None,
        extras_ms: Annotated[int, typer.Option("--extras-ms", help="Write /sim/joints and /sim/cables every this many ms; 0 leaves them out.")] = 10,
        no_write: Annotated[bool, typer.Option("--no-write", help="Do not write simulation files (report and figures only).")] = False,
        force: Annotated[bool, typer.Option("--force", help="Replace the -o file even if it holds another kind of file or a simulation of another trial.")] = False,
        plant: Annotated[Optional[Path], typer.Option("--plant", help="Plant file ({plant: {...}}, e.g. from `snake plant random`): play the motors through this physical plant (a quasi-static equilibrium at every drive sample) instead of the rigid model.")] = None,
    ) -> None:
        """Simulate trials through motors → cables → joints → tip (EPOS2 PVT at 1 ms) and compare them."""
        from snakecli.cli.common import print_json
        from snakecli.errors import InputError

        if not trials:
            raise InputError("give at least one trial file")
        if not 1 <= rate_ms <= MAX_RATE_MS:
            raise InputError(f"--rate-ms must be a whole number of ms from 1 to {MAX_RATE_MS} (a PVT segment's "
                             f"longest time), got {rate_ms}")
        rec = rate_ms * max(1, round(RECORD_MS / rate_ms)) if record_ms is None else record_ms
        if rec < rate_ms or rec % rate_ms or rec > MAX_RECORD_MS:
            raise InputError(f"--record-ms must be a multiple of --rate-ms ({rate_ms}) up to {MAX_RECORD_MS}, got {rec}")
        if extras_ms < 0 or extras_ms > MAX_RECORD_MS or (extras_ms and (extras_ms < rate_ms or extras_ms % rate_ms)):
            raise InputError(f"--extras-ms must be 0 or a multiple of --rate-ms ({rate_ms}) up to {MAX_RECORD_MS}, got {extras_ms}")
        if output is not None and len(trials) > 1:
            raise InputError("-o/--output names one file: give one trial, or leave -o out to write TRIAL.sim.mcap next to each")
        secs = parse_sections(sections)
        if not no_write:  # every output location before the work (README, "Bad input")
            from snakecli.cli.common import check_claim
            from snakecli.io.files import SIMULATION

            for trial in trials:
                check_claim(output or default_sim_output(trial), SIMULATION, force=force,
                            default_suffix=None if output else ".sim.mcap")
        # without figures only the samples the files record keep their motor, joint and cable rows
        # (the summary is of every sample): the full-rate arrays are never all alive at once
        keep_every = None if plot is not None else (rec // rate_ms,) + ((extras_ms // rate_ms,) if extras_ms else ())
        result = run(trials, rate_ms=rate_ms, sections=secs, quiet=json_out, plant=plant, keep_every=keep_every)
        outputs: list[str | None] = []
        if not no_write:
            from snakecli.cli.common import claim
            from snakecli.io import lineage
            from snakecli.io.files import all_or_none

            # every output's place first (a refusal writes nothing), then the files
            outs = [claim(output or default_sim_output(trial), SIMULATION, force=force,
                          default_suffix=None if output else ".sim.mcap",
                          same_run=lineage.of_trial(loaded.metadata.get("trial_id")))
                    for (trial, loaded, _sim) in result["runs"]]
            with all_or_none(outs) as staged:  # several trials: every simulation file or none
                for (trial, loaded, sim), out, part in zip(result["runs"], outs, staged):
                    _write_one(trial, loaded, sim, out, part, result["plants"].get(trial),
                               rec // rate_ms, (extras_ms // rate_ms) or None)
            outputs = [str(o) for o in outs]
        else:
            outputs = [None] * len(result["runs"])
        figures: list[str] = []
        if plot is not None:
            from snakecli.cli.plots_sim import write_figures

            labels = [_label(t, s) for (t, _l, s) in result["runs"]]
            figures = [str(p) for p in write_figures([s for (_t, _l, s) in result["runs"]], labels, plot, sections=secs)]
        report = {
            "trials": [{"trial": str(t), "output": o, "summary": s.summary} for (t, _l, s), o in zip(result["runs"], outputs)],
            "comparison": result["comparison"],
            "figures": figures,
            "paper": PAPER,
        }
        if json_out:
            print_json(_clean(report))
        else:
            render(report, [_label(t, s) for (t, _l, s) in result["runs"]], secs)


def _write_one(trial: Path, loaded, sim, out: Path, part: Path, pf, record_every: int,
               extras_every: int | None) -> None:
    """The simulation file of one trial, for ``out``, written at ``part`` (moved into place with the
    others); ``pf`` is the plant file simulated, or None."""
    from snakecli.io import lineage
    from snakecli.io.simulation import write_simulation
    from snakecli.io.trial import FIRST_OFFSET_KEY

    meta = {"profile_name": loaded.profile.name, "path_name": loaded.metadata.get("path_name", ""),
            "source_trial": trial.name, "control_period_s": loaded.metadata.get("control_period_s", ""),
            # the model simulated (older trials' joint 1 had d1 like the others, see read_plan)
            FIRST_OFFSET_KEY: repr(float(loaded.profile.robot.geometry.proximal_offsets[0])),
            **lineage.metadata(lineage.of_plan(trial), trial, out)}
    if "tolerance_mm" in loaded.metadata:
        meta["tolerance_mm"] = loaded.metadata["tolerance_mm"]
    attachments = {"profile.yaml": ("application/yaml", loaded.profile.text.encode()),
                   "path.csv": ("text/csv", loaded.path_text.encode())}
    if pf is not None:  # the plant simulated: its file, its hash, its text
        import hashlib

        meta["plant_file"] = Path(pf.source).name
        meta["plant_sha256"] = hashlib.sha256(pf.text.encode()).hexdigest()
        meta["plant_name"] = pf.plant.name
        attachments["plant.yaml"] = ("application/yaml", pf.text.encode())
    write_simulation(sim, part, source=trial, metadata=meta, attachments=attachments,
                     record_every=record_every, extras_every=extras_every)


def run(trials: list[Path], *, rate_ms: int, sections: tuple[int, ...], quiet: bool,
        plant: Path | None = None, keep_every: tuple[int, ...] | None = None) -> dict[str, Any]:
    """Load every trial (all checked first), simulate each (through ``plant``, a plant file, when
    given: its sizes checked against each trial's profile), compare. Returns runs, plants
    (trial → :class:`~snakecli.io.plant.PlantFile`) and comparison. ``keep_every``: the simulator's
    (per-axis rows kept only at these periods, in samples; None: all)."""
    from snakecli.core.comparison import compare
    from snakecli.core.simulator import simulate
    from snakecli.errors import InputError
    from snakecli.io.trial import read_plan

    loaded = [read_plan(t) for t in trials]
    for t, lp in zip(trials, loaded):
        n = lp.profile.robot.geometry.sections
        bad = [s for s in sections if not 1 <= s <= n]
        if bad:
            raise InputError(f"--sections: {t} has sections 1..{n}, not {bad[0]}")
    plants: dict[Path, Any] = {}
    if plant is not None:
        from snakecli.io.plant import load_plant_file

        for t, lp in zip(trials, loaded):
            plants[t] = load_plant_file(plant, lp.profile.robot)
    runs = []
    for t, lp in zip(trials, loaded):
        pl = plants[t].plant if t in plants else None
        if quiet:
            sim = simulate(lp.plan, lp.profile.robot, rate=rate_ms / 1000.0, plant=pl, keep_every=keep_every)
        else:
            from snakecli.cli.common import err_console

            what = f" through the plant {plant.name}" if pl is not None else ""
            if pl is not None and pl.elastic:
                from snakecli.core import kernels

                if kernels.cached("plant", "newton") is False:  # a fresh cache: say why the first run waits
                    what += " (first compiling the plant's kernels: once per installation, ≈ 30 s)"
            with err_console.status(f"simulating {t.name}{what} ({lp.plan.method}, {lp.plan.duration:.1f} s at {rate_ms} ms)"):
                sim = simulate(lp.plan, lp.profile.robot, rate=rate_ms / 1000.0, plant=pl, keep_every=keep_every)
        runs.append((t, lp, sim))
    return {"runs": runs, "plants": plants,
            "comparison": compare([s.summary for (_t, _l, s) in runs], sections=sections)}


def _label(trial: Path, sim) -> str:
    tol = sim.summary.get("tolerance_mm")
    return f"{sim.method}" + (f" SP {tol:g} mm" if tol is not None else "") + f" ({trial.name})"


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _f(v: Any, fmt: str = ".4g", unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:{fmt}}{(' ' + unit) if unit else ''}"


ROWS: list[tuple[str, str, str, str]] = [
    ("time_to_complete_s", "time to complete", ".2f", "s"),
    ("contour_rmse_mm", "contour error RMSE", ".4g", "mm"),
    ("contour_max_mm", "contour error max", ".4g", "mm"),
    ("in_plane_max_mm", "  in-plane max", ".4g", "mm"),
    ("out_of_plane_max_mm", "  out-of-plane max", ".4g", "mm"),
    ("via_point_max_mm", "via-point error max", ".4g", "mm"),
    ("via_point_mean_mm", "via-point error mean", ".4g", "mm"),
    ("tip_peak_speed_mm_s", "tip peak speed", ".3f", "mm/s"),
    ("motor_peak_velocity_deg_s", "motor velocity peak", ",.0f", "deg/s"),
    ("motor_rms_velocity_deg_s", "motor velocity RMS", ",.0f", "deg/s"),
    ("motor_peak_acceleration_deg_s2", "motor acceleration peak", ",.0f", "deg/s²"),
    ("motor_rms_acceleration_deg_s2", "motor acceleration RMS", ",.0f", "deg/s²"),
    ("path_motor_peak_acceleration_deg_s2", "  peak without lead-in", ",.0f", "deg/s²"),
    ("joint_peak_velocity_deg_s", "joint velocity peak", ".3f", "deg/s"),
    ("joint_rms_velocity_deg_s", "joint velocity RMS", ".3f", "deg/s"),
    ("joint_peak_acceleration_deg_s2", "joint acceleration peak", ".3f", "deg/s²"),
    ("joint_rms_acceleration_deg_s2", "joint acceleration RMS", ".3f", "deg/s²"),
    ("path_joint_peak_acceleration_deg_s2", "  peak without lead-in", ".3f", "deg/s²"),
    ("cable_peak_velocity_mm_s", "CLCS velocity peak", ".4f", "mm/s"),
    ("cable_peak_acceleration_mm_s2", "CLCS acceleration peak", ".4f", "mm/s²"),
    ("cable_rms_acceleration_mm_s2", "CLCS acceleration RMS", ".4f", "mm/s²"),
    ("path_cable_peak_acceleration_mm_s2", "  peak without lead-in", ".4f", "mm/s²"),
    ("period_motor_peak_acceleration_deg_s2", "motor accel. per period, peak", ",.0f", "deg/s²"),
    ("path_period_motor_peak_acceleration_deg_s2", "  from the path's first point", ",.0f", "deg/s²"),
    ("period_joint_peak_acceleration_deg_s2", "joint accel. per period, peak", ".3f", "deg/s²"),
    ("path_period_joint_peak_acceleration_deg_s2", "  from the path's first point", ".3f", "deg/s²"),
]


#: the plant's figures (``summary["plant"]``, simulate --plant)
PLANT_ROWS: list[tuple[str, str, str, str]] = [
    ("tip_deviation_from_rigid_max_mm", "plant: tip deviation from rigid, max", ".4g", "mm"),
    ("tip_deviation_from_rigid_rms_mm", "plant: tip deviation from rigid, RMS", ".4g", "mm"),
    ("peak_tension_n", "plant: peak cable tension", ".2f", "N"),
    ("min_tension_n", "plant: min cable tension", ".2f", "N"),
    ("slack_events", "plant: slack events", "d", ""),
    ("slack_samples", "plant: samples with a slack cable", "d", ""),
    ("min_stability_eigenvalue_n_mm_rad2", "plant: least Hessian eigenvalue", ".4g", "N·mm/rad²"),
]


def render(report: dict[str, Any], labels: list[str], sections: tuple[int, ...]) -> None:
    """Rich tables: one column per trial, then the ratios the paper quotes."""
    from rich.table import Table

    from snakecli.cli.common import console, print_table

    summaries = [tr["summary"] for tr in report["trials"]]
    t = Table(title="snake simulate" + (" — side by side" if len(summaries) > 1 else ""), show_lines=False)
    t.add_column("figure", style="bold")
    for lab in labels:
        t.add_column(lab, justify="right")
    for key, label, fmt, unit in ROWS:
        t.add_row(label, *[_f(s.get(key), fmt, unit) for s in summaries])
    for key, label, fmt, unit in (("motor_peak_acceleration_deg_s2_per_section", "motor accel. peak", ",.0f", "deg/s²"),
                                  ("joint_peak_acceleration_deg_s2_per_section", "joint accel. peak", ".3f", "deg/s²")):
        for k in sections:
            t.add_row(f"{label}, section {k}", *[_f(s[key][k - 1], fmt, unit) for s in summaries])
    if any("plant" in s for s in summaries):
        for key, label, fmt, unit in PLANT_ROWS:
            t.add_row(label, *[_f(s.get("plant", {}).get(key), fmt, unit) for s in summaries])
        t.add_row("slack cables", *[", ".join(map(str, s.get("plant", {}).get("slack_cables", []))) or "none"
                                    for s in summaries])
    t.add_row("via-point errors", *[_via_cell(s["via_point_errors_mm"]) for s in summaries])
    t.add_row("simulation file", *[tr["output"] or "—" for tr in report["trials"]])
    print_table(t)
    comp = report["comparison"]
    if comp.get("pairs"):
        base = comp["baseline"]
        r = Table(title=f"ratios to {labels[base]} (the paper: two-level as a fraction of iterative)")
        r.add_column("figure", style="bold")
        for p in comp["pairs"]:
            r.add_column(labels[p["trial"]], justify="right")
        r.add_column("paper", justify="right")
        from snakecli.core.comparison import COMPARED

        # the paper compares per-period changes of its planners' outputs: its ratios stand by ours of that kind
        motor, joint = f"{PAPER['motor_ratio']:.1%}", f"{PAPER['joint_two_level_deg_s2'] / PAPER['joint_iterative_deg_s2']:.1%}"
        paper = {"path_period_motor_peak_acceleration_deg_s2": motor, "period_motor_peak_acceleration_deg_s2": motor,
                 "path_period_joint_peak_acceleration_deg_s2": joint, "period_joint_peak_acceleration_deg_s2": joint}
        for key, label, _u in COMPARED:
            r.add_row(label, *[_f(p["ratios"].get(key), ".1%") for p in comp["pairs"]], paper.get(key, ""))
        r.add_row("joint acceleration reduction, per period, path",
                  *[_f(p["joint_acceleration_reduction"], ".1%") for p in comp["pairs"]],
                  f"{PAPER['joint_reduction']:.1%}")
        if sections:
            for key, label in (("motor_peak_acceleration_deg_s2", "max motor acceleration"),
                               ("joint_peak_acceleration_deg_s2", "max joint acceleration")):
                r.add_row(f"{label}, sections {','.join(map(str, sections))}",
                          *[_f(p["sections"][key]["ratio"], ".1%") for p in comp["pairs"]], "")
        print_table(r)
    if report["figures"]:
        console.print(f"figures: {len(report['figures'])} PNG in {Path(report['figures'][0]).parent}")
