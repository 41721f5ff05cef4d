"""Figures of `snake evaluate` (matplotlib, Agg): recorded over desired path per trial, at true
scale and with the error magnified ×N along the path normal (like the paper's Fig. 21), error
along the path (Fig. 22), and trial over reference for repeatability, in the path's own frame.

Two layers: :func:`accuracy_data` / :func:`repeatability_data` give every plotted array (tested
against the evaluation's results), the ``*_figures`` functions only draw them. Lines break where
the tracker had no points (a beam break: :func:`snakecli.cli.figures.with_gaps`); file names are
``[A-Za-z0-9._-]`` only; each figure is written under a temporary name and moved into place.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Resolution of the written PNGs, dots per inch.
DPI = 120
AXES = "xyz"


@dataclass(frozen=True)
class AccuracyData:
    """One recording, on the two robot axes ``axes`` of the path view (indices):

    ``desired`` (M, 2) the desired path; ``recorded`` (n', 2) the recorded points and
    ``magnified`` (n', 2) the same with their error ×``magnification`` from the closest path point
    (along the path normal), mm; ``start`` (2,) the first recorded point; the error series (n',) mm
    over trial time ``t`` (n',) s. Series have a NaN row at each gap in the recording (n' ≥ n).
    ``stats``: the contour-error statistics of the titles."""

    axes: tuple[int, int]
    desired: np.ndarray
    recorded: np.ndarray
    magnified: np.ndarray
    magnification: int
    start: np.ndarray
    t: np.ndarray
    contour: np.ndarray
    in_plane: np.ndarray
    out_of_plane_abs: np.ndarray
    tracking: np.ndarray
    stats: Any


@dataclass(frozen=True)
class RepeatabilityData:
    """One pair: trial and reference points (n', 2) mm on the view's axes ``basis`` (2, 3) through
    ``centre`` (3,) — the robot axes of the path's plane when the reference's trial is known
    (``frame`` "robot"), else the two principal directions of the motion in the tracker frame
    (``frame`` "tracker") — with ``desired`` (M, 2) the desired path (robot frame only, else None);
    the distance between corresponding points (n',) mm over time ``t`` (n',) s; NaN rows at gaps;
    its statistics."""

    frame: str
    centre: np.ndarray
    basis: np.ndarray
    trial: np.ndarray
    reference: np.ndarray
    desired: np.ndarray | None
    t: np.ndarray
    error: np.ndarray
    stats: Any


def path_axes(points: np.ndarray) -> tuple[int, int]:
    """The two robot axes with the largest spread (the path's plane for an axis-aligned path)."""
    spread = np.ptp(points, axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    return int(a), int(b)


def accuracy_data(row: Any) -> AccuracyData:
    """The arrays of ``<label>_path.png`` and ``<label>_error.png`` for one accuracy row."""
    from snakecli.cli.figures import magnification, with_gaps
    from snakecli.core.evaluation.timing import max_gap_for

    res, ref = row.result, row.reference
    i, j = path_axes(ref.waypoints)
    ax = [i, j]
    closest = res.position - res.error_vector
    n = magnification(np.linalg.norm(res.error_vector[:, ax], axis=1), float(np.max(np.ptp(ref.waypoints[:, ax], axis=0))))
    t, rec, mag, contour, inp, outp, track = with_gaps(
        res.t, res.position[:, ax], (closest + n * res.error_vector)[:, ax], res.contour, res.in_plane,
        np.abs(res.out_of_plane), res.tracking, max_gap=max_gap_for(res.t))
    return AccuracyData((i, j), ref.waypoints[:, ax], rec, mag, n, res.position[0, ax], t, contour, inp, outp, track,
                        res.stats("contour"))


def repeatability_data(row: Any) -> RepeatabilityData:
    """The arrays of ``<label>_repeat.png`` for one repeatability row. ``row.robot_from_tracker``
    (the reference recording registered to its trial) and ``row.path`` (the trial's desired path)
    put the view in the path's own frame; without them it is the motion's principal plane."""
    from snakecli.cli.figures import with_gaps
    from snakecli.core.evaluation.rigid import fit_plane
    from snakecli.core.evaluation.timing import max_gap_for

    res = row.result
    frame, path = getattr(row, "robot_from_tracker", None), getattr(row, "path", None)
    if frame is not None and path is not None:
        i, j = path_axes(path)
        p, r = frame.apply(res.position), frame.apply(res.reference_position)
        centre, basis, desired, kind = np.zeros(3), np.eye(3)[[i, j]], path[:, [i, j]], "robot"
    else:
        p, r = res.position, res.reference_position
        plane = fit_plane(np.vstack([p, r]))
        centre, basis, desired, kind = plane.centroid, plane.axes, None, "tracker"
    t, trial, ref, err = with_gaps(res.t, (p - centre) @ basis.T, (r - centre) @ basis.T, res.error,
                                   max_gap=max_gap_for(res.t))
    return RepeatabilityData(kind, centre, basis, trial, ref, desired, t, err, res.stats())


def accuracy_figures(rows: list[Any], outdir: Path, *, dpi: float = DPI) -> list[Path]:
    """Per trial ``<label>_path.png`` (true scale and magnified) and ``<label>_error.png``."""
    from snakecli.cli.common import significant as sig
    from snakecli.cli.figures import axis_label, pyplot, safe_name, save

    plt = pyplot()
    out = []
    for r in rows:
        d = accuracy_data(r)
        s = d.stats
        fig, axs = plt.subplots(1, 2, figsize=(12, 6.2))
        for ax, pts, title in ((axs[0], d.recorded, "true scale"),
                               (axs[1], d.magnified, f"error magnified ×{d.magnification} along the path normal")):
            ax.plot(d.desired[:, 0], d.desired[:, 1], "k--", lw=1.1, label="desired path")
            ax.plot(pts[:, 0], pts[:, 1], "-", color="tab:red", lw=1.0,
                    label="recorded" if pts is d.recorded else f"recorded, error ×{d.magnification}")
            ax.plot(*(d.start if pts is d.recorded else pts[0]), "o", color="tab:red", ms=5, mec="k", mew=0.6,
                    label="start")
            ax.set_xlabel(axis_label(f"{AXES[d.axes[0]]}, robot frame", "mm"))
            ax.set_ylabel(axis_label(f"{AXES[d.axes[1]]}, robot frame", "mm"))
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(title, fontsize=10)
            ax.legend(loc="center", fontsize=8)
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"{r.label}: recorded over desired path (contour error RMSE {sig(s.rmse, 3)} mm, "
                     f"VVE {sig(s.vve, 3)} mm²)\nrobot frame: {_frame_text(r)}", fontsize=11)
        fig.tight_layout()
        out.append(save(fig, outdir / f"{safe_name(r.label)}_path.png", dpi))
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(d.t, d.contour, lw=1.2, label="contour error")
        ax.plot(d.t, d.in_plane, lw=0.8, label="in-plane part")
        ax.plot(d.t, d.out_of_plane_abs, lw=0.8, label="out-of-plane part (|·|)")
        ax.plot(d.t, d.tracking, lw=0.8, ls=":", label="tracking error (time-based)")
        ax.set_title(f"{r.label}: RMSE {sig(s.rmse, 3)} mm, VVE {sig(s.vve, 3)} mm², max {sig(s.max, 3)} mm")
        ax.set_xlabel(axis_label("time since the trial's start", "s"))
        ax.set_ylabel(axis_label("error", "mm"))
        ax.legend(loc="best", fontsize=8)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        out.append(save(fig, outdir / f"{safe_name(r.label)}_error.png", dpi))
    return out


def _frame_text(row: Any) -> str:
    """The row's frame (a known frame, the registration, or none), for the figures' titles."""
    text = getattr(row, "frame_text", None)
    return text() if callable(text) else ("registered onto the desired path" if row.result.registered else "as recorded")


def repeat_file_name(row: Any) -> str:
    """``<reference>_vs_<trial>_repeat.png`` (``[A-Za-z0-9._-]`` only)."""
    from snakecli.cli.figures import safe_name

    return f"{safe_name(row.reference_label)}_vs_{safe_name(row.recording_label)}_repeat.png"


def repeatability_figures(rows: list[Any], outdir: Path, *, dpi: float = DPI) -> list[Path]:
    """Per pair ``<ref>_vs_<trial>_repeat.png``: trial over reference in the path's frame, and the
    distance between corresponding points over time."""
    from snakecli.cli.common import significant as sig
    from snakecli.cli.figures import axis_label, pyplot, save

    plt = pyplot()
    out = []
    for r in rows:
        d = repeatability_data(r)
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5))
        if d.desired is not None:
            ax1.plot(d.desired[:, 0], d.desired[:, 1], "--", color="0.6", lw=0.9, label="desired path")
        ax1.plot(d.reference[:, 0], d.reference[:, 1], "k-", lw=1.0, label=f"reference {r.reference_label}")
        ax1.plot(d.trial[:, 0], d.trial[:, 1], "-", color="tab:red", lw=1.0, label=f"trial {r.recording_label}")
        first = d.trial[np.flatnonzero(np.isfinite(d.trial[:, 0]))[0]]
        ax1.plot(*first, "o", color="tab:red", ms=5, mec="k", mew=0.6, label="start")
        if d.frame == "robot":
            names = [AXES[int(np.argmax(b))] for b in d.basis]
            ax1.set_xlabel(axis_label(f"{names[0]}, robot frame", "mm"))
            ax1.set_ylabel(axis_label(f"{names[1]}, robot frame", "mm"))
        else:
            ax1.set_xlabel(axis_label("u, tracker frame, principal axis", "mm"))
            ax1.set_ylabel(axis_label("v, tracker frame, principal axis", "mm"))
        ax1.set_aspect("equal", adjustable="datalim")
        ax1.legend(loc="center", fontsize=8)
        ax1.grid(True, alpha=0.3)
        ax2.plot(d.t, d.error, lw=1.0)
        ax2.set_xlabel(axis_label(f"time since motion start, matched by {r.result.match}", "s"))
        ax2.set_ylabel(axis_label("distance between corresponding points", "mm"))
        ax2.set_title(f"{r.label}: RMSE {sig(d.stats.rmse, 3)} mm, VVE {sig(d.stats.vve, 3)} mm²")
        ax2.grid(True, alpha=0.3)
        fig.tight_layout()
        out.append(save(fig, outdir / repeat_file_name(r), dpi))
    return out
