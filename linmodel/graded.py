"""The graded wall-angle grid: the paper loop (Sec. 3) with coarse steps between the requested
outputs and steps shrinking geometrically toward each of them.

Why it works (benchmarks/results/bench_memory.csv): in the deterministic window the paper loop's
first-order error in dtheta is *local in theta*. At L = 30 a run with dtheta = 4e-3 up to
theta = 4.9 and 1.25e-4 for the last 0.1 has the slip field at theta = 5 of fine steps all the
way, to six digits, while fine steps to 4.9 and coarse ones after it keep most of the coarse
error (4.5e-3 against 4.9e-3). The state forgets how it was stepped within about 0.1 in theta,
so only the steps just before an output need to be small (bench_ladder.csv, `graded` rows). Late, chaotic
measures (total slip, torque at theta = 20) carry the history of the zones' competition and heal
only with a long fine approach; see the benchmark before using it for them.
"""
from __future__ import annotations

import math

import numpy as np

from .equilibrium import initial_state
from .infra import finite
from .operators import build_operators
from .scene import Scene, SceneError
from .solver import LinearSolver
from .stepping import StepContext, step_at


def check_grading(dtheta: float, grading: float, dtheta_min: float):
    """The graded grid's parameters as floats, or a SceneError naming the one out of range."""
    dtheta, grading, dtheta_min = (finite(n, v) for n, v in
                                   (("dtheta", dtheta), ("grading", grading), ("dtheta_min", dtheta_min)))
    if dtheta <= 0:
        raise SceneError(f"dtheta must be > 0, got {dtheta}")
    if grading <= 0:
        raise SceneError(f"grading must be > 0, got {grading}")
    if not 0 < dtheta_min <= dtheta:
        raise SceneError(f"dtheta_min must be in (0, dtheta = {dtheta}], got {dtheta_min}")
    return dtheta, grading, dtheta_min


def graded_grid(theta_start: float, targets, dtheta: float, grading: float, dtheta_min: float) -> np.ndarray:
    """Wall angles from ``theta_start`` through every target (sorted, each on the grid).

    Step toward the next target ``t``: ``h = min(dtheta, max(dtheta_min, grading (t - theta)))``;
    a step that would leave less than ``dtheta_min / 2`` before ``t`` lands on ``t`` instead.
    """
    dtheta, grading, dtheta_min = check_grading(dtheta, grading, dtheta_min)
    tg = sorted({float(t) for t in targets if t > theta_start})
    # steps: coarse part + a geometric approach of about log(dtheta/dtheta_min)/grading per target
    span = (tg[-1] - theta_start) if tg else 0.0
    est = span / dtheta + len(tg) * (math.log(dtheta / dtheta_min) / min(grading, 1.0) + 2)
    if est > 5e7:
        raise SceneError(f"the graded grid would need about {est:.3g} steps (limit 5e7)")
    pts = [float(theta_start)]
    th = float(theta_start)
    for t in tg:
        while th < t:
            h = min(dtheta, max(dtheta_min, grading * (t - th)))
            th = t if th + h > t - 0.5 * dtheta_min else th + h
            pts.append(th)
    return np.array(pts)


def loop_on_grid(scene: Scene, grid):
    """The paper loop (equilibrium, then eq. (14)'s slip update) on any increasing grid of wall
    angles, from the initial state ``Psi^0``; returns ``(ops, Psi0, Psi)`` at the last point.

    For experiments with step sequences (benchmarks/bench_model.py, part ``memory``); the grid
    should start at or after the onset, since nothing before it slips."""

    grid = np.asarray(grid, dtype=float)
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(np.diff(grid) <= 0) or grid[0] < 0:
        raise SceneError("grid must be a non-empty, finite, strictly increasing sequence of wall angles >= 0")
    ops = build_operators(scene)
    Psi0 = initial_state(ops).Psi0
    ctx = StepContext(ops, LinearSolver(ops.K, "splu"), 1.0)
    Psi = Psi0.copy()
    for th in grid:
        Psi = step_at(ctx, float(th), Psi)[4]
    return ops, Psi0, Psi
