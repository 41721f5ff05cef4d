"""The Leica AT960 in software: sample a true tip trajectory like the tracker would.

Given the tip's true positions (robot frame, from a simulation or a plan), produce what the
tracker logs: 15 points/s on the tracker's own clock, in the tracker's frame (a random but
plausible rigid transform: the instrument 1.5–2 m from the robot), with the instrument's noise,
optional beam breaks (no rows while the beam is lost) and optional extra robot error models:

* noise: isotropic Gaussian with standard deviation ``noise_floor_mm + noise_per_m_mm × d`` per
  axis, d the distance from the tracker in m (the AT960's ±10 µm + 5 µm/m, taken as 1σ);
* ``scatter_mm``: trial-to-trial repeatability scatter, a smooth random 3-D deviation (a sum of
  sinusoids with periods ``scatter_period_s`` and random phases, seeded), RMS magnitude
  ``scatter_mm``; two seeds give two trials whose corresponding points differ by ~√2 × scatter;
* ``bias_mm``: a systematic error that repeats on every trial (does not depend on the seed), a
  smooth position-dependent field of RMS magnitude ≈ ``bias_mm`` over a 120 mm square, which
  registration cannot absorb: it worsens accuracy, not repeatability.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snakecli.core.evaluation.rigid import Rigid
from snakecli.core.so3 import random_rotation


@dataclass(frozen=True)
class TrackerModel:
    """Instrument: ``rate_hz`` (15), noise σ = ``noise_floor_mm`` + ``noise_per_m_mm`` · d[m],
    distance to the robot drawn from ``distance_m`` (m)."""

    rate_hz: float = 15.0
    noise_floor_mm: float = 0.010
    noise_per_m_mm: float = 0.005
    distance_m: tuple[float, float] = (1.5, 2.0)


# Model parameters as field lists (a table: rows of one shape, which a duplicates scan pairs; data, not a copy).
@dataclass(frozen=True)
class RobotErrorModel:
    """Extra robot errors added to the true tip before measuring (mm, s); see the module doc."""

    scatter_mm: float = 0.0
    scatter_period_s: tuple[float, float] = (4.0, 40.0)
    bias_mm: float = 0.0
    bias_length_mm: float = 240.0


@dataclass(frozen=True)
class BeamBreak:
    """The beam is lost from ``start_s`` (trial time) for ``duration_s``."""

    start_s: float
    duration_s: float


@dataclass(frozen=True)
class SimulatedRecording:
    """What the simulated tracker logged.

    Attributes:
        t: (n,) trial time of each logged point, s (the truth; exports carry ``clock``).
        clock: (n,) tracker controller time stamps, s (epoch-like).
        position: (n, 3) mm in the tracker frame.
        true_position: (n, 3) robot-frame tip incl. robot error models, before noise, mm.
        tracker_from_robot: the tracker frame's placement.
        clock_at_trial_start: tracker clock at trial time 0, s.
        dropped: samples lost to beam breaks.
    """

    t: np.ndarray
    clock: np.ndarray
    position: np.ndarray
    true_position: np.ndarray
    tracker_from_robot: Rigid
    clock_at_trial_start: float
    dropped: int
    info: dict = field(default_factory=dict)


def random_tracker_frame(rng: np.random.Generator, centre_mm: np.ndarray,
                         distance_m: tuple[float, float] = (1.5, 2.0)) -> Rigid:
    """tracker_from_robot: a uniformly random orientation, the robot point ``centre_mm`` (3,)
    placed at a distance drawn from ``distance_m`` from the tracker's origin."""
    R = random_rotation(rng)  # the draws and matrix of scipy's Rotation.random(random_state=rng)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    d = rng.uniform(*distance_m) * 1000.0
    return Rigid(R, d * u - R @ np.asarray(centre_mm, dtype=float))


def scatter_field(t: np.ndarray, rms_mm: float, rng: np.random.Generator,
                  periods_s: tuple[float, float] = (4.0, 40.0), terms: int = 6) -> np.ndarray:
    """Smooth random deviation (N, 3) mm at times t (N,), RMS magnitude ≈ ``rms_mm``."""
    if rms_mm <= 0:
        return np.zeros((np.size(t), 3))
    periods = np.exp(rng.uniform(np.log(periods_s[0]), np.log(periods_s[1]), size=(terms, 3)))
    phases = rng.uniform(0, 2 * np.pi, size=(terms, 3))
    amps = rng.normal(size=(terms, 3))
    amps *= rms_mm / np.sqrt(0.5 * np.sum(amps ** 2))
    arg = 2 * np.pi * np.asarray(t)[:, None, None] / periods[None] + phases[None]
    return np.sum(amps[None] * np.sin(arg), axis=1)


def bias_field(p: np.ndarray, rms_mm: float, length_mm: float = 240.0) -> np.ndarray:
    """Deterministic position-dependent error (N, 3) mm at robot-frame points p (N, 3)."""
    if rms_mm <= 0:
        return np.zeros_like(p)
    k = 2 * np.pi / length_mm
    x, y = p[:, 0], p[:, 1]
    f = np.stack([np.sin(k * y + 0.3), np.sin(k * x + 1.1), 0.5 * np.cos(k * (x + y))], axis=1)
    return rms_mm / np.sqrt(0.5 + 0.5 + 0.125) * f


def simulate_tracker(tip_t: np.ndarray, tip_position: np.ndarray, *, seed: int | None = None,
                     model: TrackerModel = TrackerModel(), errors: RobotErrorModel = RobotErrorModel(),
                     beam_breaks: tuple[BeamBreak, ...] = (), pre_s: float = 2.0, post_s: float = 1.0,
                     tracker_from_robot: Rigid | None = None, clock_start: float | None = None,
                     frame_seed: int | None = None, centre_mm: np.ndarray | None = None) -> SimulatedRecording:
    """Sample the tip (``tip_t`` (K,) s, ``tip_position`` (K, 3) mm robot frame) like an AT960.

    The tracker runs from ``pre_s`` before the trial's start to ``post_s`` after its end (the tip
    at rest there), with a random phase of its sampling grid. ``seed`` fixes every random choice;
    ``frame_seed``, when given, draws the tracker's placement separately, so trials simulated
    with different seeds share one tracker frame (the instrument did not move between them) —
    provided they share ``centre_mm`` too: the robot point the tracker is placed around (default
    the mean of this trial's tip; give a point of the robot, e.g. its straight tool point, for a
    frame that does not depend on the trial).
    """
    rng = np.random.default_rng(seed)
    tip_t = np.asarray(tip_t, dtype=float)
    tip_position = np.asarray(tip_position, dtype=float)
    dt = 1.0 / model.rate_hz
    phase = rng.uniform(0.0, dt)
    t = np.arange(tip_t[0] - pre_s + phase, tip_t[-1] + post_s, dt)
    true = np.stack([np.interp(t, tip_t, tip_position[:, d]) for d in range(3)], axis=1)
    true = true + scatter_field(t - tip_t[0], errors.scatter_mm, rng, errors.scatter_period_s)
    true = true + bias_field(true, errors.bias_mm, errors.bias_length_mm)
    frame_rng = rng if frame_seed is None else np.random.default_rng(frame_seed)
    centre = tip_position.mean(axis=0) if centre_mm is None else np.asarray(centre_mm, dtype=float)
    frame = tracker_from_robot or random_tracker_frame(frame_rng, centre, model.distance_m)
    meas = frame.apply(true)
    dist_m = np.linalg.norm(meas, axis=1) / 1000.0
    sigma = model.noise_floor_mm + model.noise_per_m_mm * dist_m
    meas = meas + rng.normal(size=meas.shape) * sigma[:, None]
    keep = np.ones(t.size, dtype=bool)
    for b in beam_breaks:
        keep &= ~((t >= b.start_s) & (t < b.start_s + b.duration_s))
    c0 = float(rng.uniform(1.7e9, 1.8e9)) if clock_start is None else float(clock_start)
    clock = c0 + (t - tip_t[0])
    return SimulatedRecording(
        t=t[keep], clock=clock[keep], position=meas[keep], true_position=true[keep],
        tracker_from_robot=frame, clock_at_trial_start=c0, dropped=int(np.count_nonzero(~keep)),
        info={"seed": seed, "rate_hz": model.rate_hz, "noise_floor_mm": model.noise_floor_mm,
              "noise_per_m_mm": model.noise_per_m_mm, "scatter_mm": errors.scatter_mm,
              "bias_mm": errors.bias_mm, "pre_s": pre_s, "post_s": post_s},
    )
