"""`snake measure`: tracker recordings in (import a tracker export, or a simulated AT960), out as
measurement MCAP files; ``--export`` writes CSV / TUM copies, ``snake measure export`` does so
for any recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from snakecli.errors import InputError

measure_app = typer.Typer(
    name="measure",
    help="Bring laser-tracker recordings in: import an export, or simulate an AT960.",
    no_args_is_help=True,
)

ExportOpt = Annotated[
    Optional[list[Path]],
    typer.Option("--export", help="Also write the recording as CSV (.csv) or TUM (.tum/.txt, metres). Repeatable."),
]


ForceOpt = Annotated[bool, typer.Option("--force", help="Replace an existing recording (or a file of another kind) at -o / --export.")]


def _write_exports(paths: list[Path] | None, t, position, status, source_time) -> list[str]:
    from snakecli.io.tracker import write_export

    done = []
    for p in paths or []:
        write_export(p, t, position, status, source_time)
        done.append(str(p))
    return done


def _check_exports(paths: list[Path] | None, *, force: bool = False) -> list[Path]:
    """The export files to write: known extensions, and nothing replaced that must not be."""
    from snakecli.cli.common import claim
    from snakecli.io.tracker import export_kind

    for p in paths or []:
        if p.suffix.lower() not in (".csv", ".tum", ".txt"):
            raise InputError(f"--export {p}: unknown extension {p.suffix!r}; allowed: .csv, .tum, .txt (TUM)")
    from snakecli.cli.common import check_output

    for p in paths or []:
        check_output(p)  # before any work: a folder that cannot take it is refused now
    return [claim(p, export_kind(p), force=force) for p in paths or []]


def _claim_recording(output: Path, force: bool) -> Path:
    """A recording records a run: an existing one is never replaced without --force."""
    from snakecli.cli.common import check_output, claim
    from snakecli.io.files import RECORDING

    check_output(output)
    return claim(output, RECORDING, force=force)


def _lineage(source: Path, output: Path) -> dict[str, str]:
    """The lineage keys of a recording made from ``source`` (a plan, or a simulation of one)."""
    from snakecli.io import lineage

    ref, trial = lineage.from_source(source)
    return lineage.metadata(ref, trial, output)


def _copy_of(keys: dict[str, str]) -> dict[str, str]:
    """``trial`` and ``trial_sha256`` also in ``snake.measurement``, where readers of earlier files look."""
    return {k: keys[k] for k in ("trial", "trial_sha256") if k in keys}


#: the simulated AT960's highest rate, Hz (Leica's data sheet: 1,000 points/s)
AT960_MAX_RATE_HZ = 1000.0


def _parse_break(spec: str):
    import math

    from snakecli.core.tracker_sim import BeamBreak
    from snakecli.io.yamlsafe import quote

    try:
        a, b = spec.split(":")
        start, dur = float(a), float(b)
    except ValueError:
        raise InputError(f"--beam-break {quote(spec)}: expected START:DURATION in seconds of trial time, e.g. 20:1.5") from None
    if not (math.isfinite(start) and math.isfinite(dur)):
        raise InputError(f"--beam-break {quote(spec)}: START and DURATION must be finite numbers of seconds")
    if dur <= 0:
        raise InputError(f"--beam-break {quote(spec)}: the duration must be > 0 s")
    return BeamBreak(start, dur)


@measure_app.command("import")
def import_cmd(
    export: Annotated[Path, typer.Argument(help="Tracker export: SA ASCII point export, CSV or TXT.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Measurement file to write (.mcap).")],
    trial: Annotated[Optional[Path], typer.Option("--trial", help="Plan trial (.mcap) to align the recording to.")] = None,
    columns: Annotated[Optional[str], typer.Option("--columns", help="Column roles in order ('name,x,y,z,t', '-' skips) or 'x=3,y=4,z=5,t=Time'.")] = None,
    units: Annotated[Optional[str], typer.Option("--units", help="Units of the coordinates: mm, cm, m, in (default: from the header or detected).")] = None,
    time_format: Annotated[Optional[str], typer.Option("--time-format", help="strptime format of the time column, e.g. '%d.%m.%Y %H:%M:%S.%f'.")] = None,
    rate: Annotated[float, typer.Option("--rate", help="Sampling rate (Hz) when the export has no time stamps.")] = 15.0,
    separator: Annotated[Optional[str], typer.Option("--separator", help="Field separator: ',', ';', tab, space (default: detected).")] = None,
    decimal: Annotated[Optional[str], typer.Option("--decimal", help="Decimal mark '.' or ',' (default: detected).")] = None,
    time_offset: Annotated[Optional[float], typer.Option("--time-offset", help="Trial start on the export's clock, s after its first row (skips estimation).")] = None,
    align: Annotated[str, typer.Option("--align", help="Time alignment to the trial: fit (speed profile) or onset.")] = "fit",
    export_to: ExportOpt = None,
    force: ForceOpt = False,
) -> None:
    """Read a tracker export and write a measurement MCAP, aligned in time to TRIAL."""
    import numpy as np

    from snakecli.core.evaluation.timing import estimate_time_offset
    from snakecli.io.measurement import load_reference, write_measurement
    from snakecli.io.tracker import read_tracker

    from snakecli.io.tracker import MAX_SPAN_S

    if align not in ("fit", "onset"):
        raise InputError(f"--align {align!r}: allowed: fit, onset")
    if time_offset is not None and not abs(time_offset) <= MAX_SPAN_S:
        raise InputError(f"--time-offset {time_offset:g} s: at most a year ({MAX_SPAN_S:g} s) either way, as "
                         f"a recording's own time stamps")
    if decimal not in (None, ".", ","):
        raise InputError(f"--decimal {decimal!r}: allowed: '.' or ','")
    sep = {"tab": "tab", "\\t": "tab", "space": "space", " ": "space"}.get(separator or "", separator)
    export_to = _check_exports(export_to, force=force)
    output = _claim_recording(output, force)
    ref = load_reference(trial) if trial is not None else None
    extent = None
    if ref is not None:
        extent = float(np.max(np.ptp(ref.waypoints, axis=0)))
    data = read_tracker(export, columns=columns, units=units, time_format=time_format, rate_hz=rate,
                        delimiter=sep, decimal=decimal, expected_extent_mm=extent)
    from snakecli.io.tracker import check_moves

    check_moves(data)
    ok = data.ok
    if time_offset is not None:
        offset, how = float(time_offset), "option"
    elif ref is not None:
        from snakecli.errors import EvaluationError

        try:
            offset = estimate_time_offset(data.time[ok], data.position[ok], ref.t, ref.position, method=align).offset_s
        except EvaluationError as exc:
            raise InputError(f"{export}: cannot align to {trial}: {exc}; give --time-offset") from None
        how = align
    else:
        offset, how = 0.0, "none"
    t = data.time - offset
    meta = {
        "source_file": str(export), "format": data.format, "units": data.units, "time_offset_s": repr(float(offset)),
        "rate_hz": repr(float(data.rate_hz)), "points": str(int(np.count_nonzero(ok))), "dropped": str(data.dropped),
        "time_alignment": how, "units_source": data.units_source, "time_source": data.time_source,
        "first_source_time": data.first_source_time or "", "columns": ",".join(data.columns),
        "separator": data.delimiter, "decimal": data.decimal,
    }
    keys = _lineage(trial, output) if trial is not None else {}
    from snakecli.io.files import all_or_none

    with all_or_none([output, *export_to]) as staged:  # the recording and its exports, or none of them
        write_measurement(staged[0], t, data.position, data.status, data.source_time, {**meta, **_copy_of(keys)},
                          source=export, lines=data.line, lineage=keys)
        _write_exports(staged[1:], t, data.position, data.status, data.source_time)
    done = [str(p) for p in export_to]
    typer.echo(
        f"wrote {output}: {int(np.count_nonzero(ok))} points, {data.dropped} dropped, {data.format} "
        f"({data.units} from {data.units_source}, time from {data.time_source}), "
        f"time offset {offset:.3f} s ({how})" + (f"; exported {', '.join(done)}" if done else "")
    )


@measure_app.command("simulate")
def simulate_cmd(
    source: Annotated[Path, typer.Argument(help="Simulation (.mcap with /sim/tip) or plan trial (its planned tip is the truth).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Measurement file to write (.mcap).")],
    seed: Annotated[Optional[int], typer.Option("--seed", help="Random seed of this trial (noise, scatter, sampling phase); without it one is drawn, printed and recorded.", show_default="drawn")] = None,
    frame_seed: Annotated[int, typer.Option("--frame-seed", help="Seed of the tracker's placement; keep it for trials of one session (the tracker did not move).")] = 0,
    rate: Annotated[float, typer.Option("--rate", help="Tracker sampling rate, Hz.")] = 15.0,
    noise_um: Annotated[float, typer.Option("--noise-um", help="Noise floor (1 sigma per axis), µm.")] = 10.0,
    noise_um_per_m: Annotated[float, typer.Option("--noise-um-per-m", help="Noise growth with distance, µm/m.")] = 5.0,
    scatter: Annotated[float, typer.Option("--scatter", help="Robot repeatability scatter (RMS), mm.")] = 0.0,
    bias: Annotated[float, typer.Option("--bias", help="Systematic robot error repeated every trial (RMS), mm.")] = 0.0,
    beam_break: Annotated[Optional[list[str]], typer.Option("--beam-break", help="START:DURATION (s of trial time) the beam is lost. Repeatable.")] = None,
    pre: Annotated[float, typer.Option("--pre", help="Tracker starts this long before the trial, s.")] = 2.0,
    post: Annotated[float, typer.Option("--post", help="Tracker stops this long after the trial, s.")] = 1.0,
    export_to: ExportOpt = None,
    force: ForceOpt = False,
) -> None:
    """An AT960 in software: sample the true tip at RATE Hz in a random tracker frame, with noise."""
    from snakecli.core.tracker_sim import RobotErrorModel, TrackerModel, simulate_tracker
    from snakecli.io.measurement import load_tip_source, write_measurement

    from snakecli.io.tracker import MAX_RATE_HZ, MIN_RATE_HZ

    if not (MIN_RATE_HZ <= rate <= MAX_RATE_HZ):
        raise InputError(f"--rate must be a rate from {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} Hz, got {rate:g}")
    if max(pre, post) > 3600:
        raise InputError(f"--pre and --post must be at most 3600 s, got {pre:g} and {post:g}")
    if min(noise_um, noise_um_per_m, scatter, bias, pre, post) < 0:
        raise InputError("--noise-um, --noise-um-per-m, --scatter, --bias, --pre and --post must be >= 0")
    if rate > AT960_MAX_RATE_HZ:
        raise InputError(f"--rate {rate:g} Hz: the AT960 measures at most {AT960_MAX_RATE_HZ:g} points a second")
    for opt, v, most in (("--noise-um", noise_um, 1e6), ("--noise-um-per-m", noise_um_per_m, 1e6),
                         ("--scatter", scatter, 1000.0), ("--bias", bias, 1000.0)):
        if v > most:
            raise InputError(f"{opt} {v:g}: at most {most:g} (an error beyond it is no measurement of the tip)")
    if (seed is not None and seed < 0) or frame_seed < 0:
        raise InputError(f"--seed {seed} --frame-seed {frame_seed}: seeds must be whole numbers >= 0")
    breaks = tuple(_parse_break(b) for b in beam_break or [])
    export_to = _check_exports(export_to, force=force)
    output = _claim_recording(output, force)
    tip_t, tip_p, kind, station = load_tip_source(source, station=True)
    drawn = seed is None
    if drawn:  # draw one and record it, so that this recording can be made again
        import secrets

        seed = secrets.randbits(32)
    sim = simulate_tracker(
        tip_t, tip_p, seed=seed,
        model=TrackerModel(rate_hz=rate, noise_floor_mm=noise_um / 1000.0, noise_per_m_mm=noise_um_per_m / 1000.0),
        errors=RobotErrorModel(scatter_mm=scatter, bias_mm=bias), beam_breaks=breaks, pre_s=pre, post_s=post,
        frame_seed=frame_seed, centre_mm=station,
    )
    if sim.t.size == 0:
        raise InputError("the beam breaks cover the whole recording; nothing to write")
    status = ["ok"] * sim.t.size
    stime = [f"{c:.6f}" for c in sim.clock]
    offset = sim.clock_at_trial_start - sim.clock[0]
    meta = {
        "source_file": str(source), "format": "simulated-at960", "units": "mm", "time_offset_s": repr(float(offset)),
        "rate_hz": repr(float(rate)), "points": str(sim.t.size), "dropped": str(sim.dropped), "time_alignment": "truth",
        "units_source": "simulation", "time_source": "controller clock", "first_source_time": stime[0],
        "source_kind": kind, "seed": str(seed), "seed_source": "drawn" if drawn else "option",
    }
    keys = _lineage(source, output)
    meta.update(_copy_of(keys))
    fr = sim.tracker_from_robot
    truth = {"tracker_from_robot": {"rotation": fr.rotation.tolist(), "translation_mm": fr.translation.tolist()},
             "clock_at_trial_start_s": sim.clock_at_trial_start, "frame_seed": frame_seed,
             "station_point_mm": None if station is None else [float(v) for v in station], **sim.info,
             "beam_breaks": [[b.start_s, b.duration_s] for b in breaks]}
    from snakecli.io.files import all_or_none

    with all_or_none([output, *export_to]) as staged:  # the recording and its exports, or none of them
        write_measurement(staged[0], sim.t, sim.position, status, stime, meta, source=source,
                          extra_records={"snake.truth": truth}, lineage=keys)
        _write_exports(staged[1:], sim.t, sim.position, status, stime)
    done = [str(p) for p in export_to]
    typer.echo(f"wrote {output}: {sim.t.size} points at {rate:g} Hz from {kind} {source}, {sim.dropped} lost to beam breaks, "
               f"seed {seed}" + (" (drawn; --seed repeats it)" if drawn else "")
               + (f"; exported {', '.join(done)}" if done else ""))


@measure_app.command("export")
def export_cmd(
    recording: Annotated[Path, typer.Argument(help="Measurement file (.mcap).")],
    export_to: Annotated[list[Path], typer.Option("--export", help="CSV (.csv) or TUM (.tum/.txt) file to write. Repeatable.")],
    force: Annotated[bool, typer.Option("--force", help="Replace a file of another kind at --export.")] = False,
) -> None:
    """Write a measurement as CSV and/or TUM (t x y z qx qy qz qw, metres)."""
    from snakecli.io.measurement import read_measurement

    export_to = _check_exports(export_to, force=force)
    m = read_measurement(recording)
    from snakecli.io.files import all_or_none

    with all_or_none(list(export_to)) as staged:
        _write_exports(staged, m.t, m.position, m.status, m.source_time)
    done = [str(p) for p in export_to]
    typer.echo(f"exported {recording} to {', '.join(done)}")


def register(app: typer.Typer) -> None:
    app.add_typer(measure_app, name="measure")
