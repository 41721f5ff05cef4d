"""A desired path: an ordered polyline of tip positions, optionally with orientations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathSpec:
    """Desired tip path.

    Attributes:
        points: (M, 3) mm, M ≥ 2, no two consecutive points equal.
        orientations: (M, 4) quaternions (x, y, z, w) or ``None`` (hold the start orientation).
        name: shown in messages and stored in trial metadata.
        lines: (M,) the source line of each point (1-based), for error messages.
    """

    points: np.ndarray
    orientations: np.ndarray | None
    name: str
    lines: tuple[int, ...]

    def where(self, i: int) -> str:
        """``name line L`` of point i, for messages."""
        if 0 <= i < len(self.lines):
            return f"{self.name} line {self.lines[i]}"
        return self.name

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())
