"""Figures of `snake evaluate` (matplotlib, Agg): recorded over desired path per trial (like the
paper's Fig. 21), error along the path (Fig. 22), and trial over reference for repeatability.
Each figure is written under a temporary name and moved into place."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    from snakecli.io.files import output_file

    with output_file(path, "--plot"):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
        os.close(fd)
        try:
            fig.savefig(tmp, dpi=120)
            os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
    return path


def _plane_axes(points: np.ndarray) -> tuple[int, int]:
    """The two robot axes with the largest spread (the path's plane for an axis-aligned path)."""
    spread = np.ptp(points, axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    return int(a), int(b)


def accuracy_figures(rows: list[Any], outdir: Path) -> list[Path]:
    """Per trial ``<label>_path.png`` and ``<label>_error.png``."""
    plt = _plt()
    out = []
    for r in rows:
        res, ref = r.result, r.reference
        i, j = _plane_axes(ref.waypoints)
        names = "xyz"
        fig, ax = plt.subplots(figsize=(6, 6))
        ax.plot(ref.waypoints[:, i], ref.waypoints[:, j], "k--", lw=1.2, label="desired path")
        ax.plot(res.position[:, i], res.position[:, j], "-", color="tab:red", lw=1.0, label="recorded")
        ax.plot(res.position[0, i], res.position[0, j], "o", color="tab:red", ms=4)
        ax.set_xlabel(f"{names[i]} (mm, robot frame)")
        ax.set_ylabel(f"{names[j]} (mm, robot frame)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{r.label}: recorded over desired path")
        ax.legend(loc="best")
        ax.grid(True, alpha=0.3)
        out.append(_save(fig, outdir / f"{r.label}_path.png"))
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(res.t, res.contour, lw=1.2, label="contour error")
        ax.plot(res.t, res.in_plane, lw=0.8, label="in-plane part")
        ax.plot(res.t, np.abs(res.out_of_plane), lw=0.8, label="out-of-plane part (|·|)")
        ax.plot(res.t, res.tracking, lw=0.8, ls=":", label="tracking error (time-based)")
        s = res.stats("contour")
        ax.set_title(f"{r.label}: RMSE {s.rmse:.3f} mm, VVE {s.vve:.3f} mm², max {s.max:.3f} mm")
        ax.set_xlabel("time since the trial's start (s)")
        ax.set_ylabel("error (mm)")
        ax.legend(loc="best", fontsize=8)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        out.append(_save(fig, outdir / f"{r.label}_error.png"))
        plt.close(fig)
    return out


def repeatability_figures(rows: list[Any], outdir: Path) -> list[Path]:
    """Per pair ``<label>_repeat.png``: trial over reference (tracker frame) and error over time."""
    plt = _plt()
    out = []
    for r in rows:
        res = r.result
        both = np.vstack([res.position, res.reference_position])
        c = both.mean(axis=0)
        _u, _s, vt = np.linalg.svd(both - c, full_matrices=False)
        a = (res.position - c) @ vt[:2].T
        b = (res.reference_position - c) @ vt[:2].T
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5))
        ax1.plot(b[:, 0], b[:, 1], "k-", lw=1.0, label=f"reference {r.reference_label}")
        ax1.plot(a[:, 0], a[:, 1], "-", color="tab:red", lw=1.0, label=f"trial {r.recording_label}")
        ax1.set_xlabel("u (mm, in the motion's plane)")
        ax1.set_ylabel("v (mm, in the motion's plane)")
        ax1.set_aspect("equal", adjustable="datalim")
        ax1.legend(loc="best", fontsize=8)
        ax1.grid(True, alpha=0.3)
        s = res.stats()
        ax2.plot(res.t, res.error, lw=1.0)
        ax2.set_xlabel(f"time since motion start (s), matched by {res.match}")
        ax2.set_ylabel("distance between corresponding points (mm)")
        ax2.set_title(f"{r.label}: RMSE {s.rmse:.3f} mm, VVE {s.vve:.3f} mm²")
        ax2.grid(True, alpha=0.3)
        fig.tight_layout()
        out.append(_save(fig, outdir / f"{r.label}_repeat.png"))
        plt.close(fig)
    return out
