"""The shared geometry as LIGGGHTS sees it: the engine's coordinate frame (the turning wall's
pivot at the origin, that wall on the x axis), the dashpots, the time step, the turning plan,
the dither's size and the wall meshes' nodes."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..geometry import Geometry, rotation
from .options import DeckError, LiggghtsOptions


@dataclasses.dataclass(frozen=True)
class EngineFrame:
    """Engine frame: ``p_lig = R (p_model - pivot)``; vectors ``v_lig = R v_model``."""

    R: np.ndarray
    pivot: np.ndarray

    def to_lig(self, p):
        return (np.asarray(p, float) - self.pivot) @ self.R.T

    def to_model(self, p):
        return np.asarray(p, float) @ self.R + self.pivot

    def vec_to_model(self, v):
        return np.asarray(v, float) @ self.R


@dataclasses.dataclass(frozen=True)
class DeckGeometry:
    """The shared geometry seen by LIGGGHTS: its frame, dashpots, time step and turning plan."""

    g: Geometry
    options: LiggghtsOptions

    @property
    def frame(self) -> EngineFrame:
        ang = 0.0 if self.g.scene.rotating == "xi" else -self.g.scene.a0
        return EngineFrame(R=rotation(ang), pivot=self.g.pivot)

    def dashpots(self):
        """(c_disk_disk, c_disk_wall) normal dashpot coefficients, force per velocity."""
        u, z = self.g.units, self.options.zeta
        return 2 * z * math.sqrt(u.kn * 0.5 * u.m), 2 * z * math.sqrt(self.g.kw * u.kn * u.m)

    def dt(self):
        """Stable step of the damped oscillator at the bound: ``2/w (sqrt(1+z^2) - z)``, with
        ``z = c / (2 m w)`` from a Gershgorin bound ``c`` of the dashpots (same counting)."""
        g = self.g
        w = g.omega_max()
        c_dd, c_dw = self.dashpots()
        cd = c_dd * (1.0 + self.options.zeta_t / max(self.options.zeta, 1e-300) * math.sqrt(g.scene.kt))
        c0 = abs(math.cos(g.scene.a0))
        c = max(2 * 4 * cd, 2 * 3 * cd + c_dw, 2 * 2 * cd + c_dw * (1 + c0)) / g.units.m
        z = 0.5 * c / w
        return g.protocol.dt_safety * 2.0 / w * (math.sqrt(1.0 + z * z) - z)

    def turning_plan(self):
        """(steps per history interval, omega, number of intervals, snapshot interval indices)."""
        p = self.g.protocol
        h = p.history_dtheta
        n_int = p.theta_end / h
        if abs(n_int - round(n_int)) > 1e-9:
            raise DeckError(f"theta_end = {p.theta_end} must be a multiple of history_dtheta = {h} "
                            "(the deck turns the wall an exact number of steps per history interval)")
        n_int = int(round(n_int))
        snaps = {}
        for t in p.snapshots:
            k = t / h
            if abs(k - round(k)) > 1e-9:
                raise DeckError(f"snapshot theta {t} is not a multiple of history_dtheta = {h}")
            snaps[int(round(k))] = t
        dt = self.dt()
        dalpha = h * self.g.rad_per_theta
        per = p.history_fine[2] if p.history_fine else 1  # the fine rows land on steps too
        n_h = per * max(1, math.ceil(dalpha / (per * p.rate * dt) - 1e-9))
        omega = dalpha / (n_h * dt)
        return n_h, omega, n_int, snaps

    def fine_chunks(self) -> tuple[int, int] | None:
        """The turning loop's chunks (from 1; the intervals after the last whole chunk are chunk
        ``n_int // check_every + 1``) that dump every ``n_h / per`` steps: those that hold a row
        of ``history_fine``. None: no fine rows."""
        p = self.g.protocol
        if not p.history_fine:
            return None
        a, b, _ = p.history_fine
        h, c = p.history_dtheta, self.options.check_every
        ia, ib = round(a / h), round(b / h)  # the fine rows lie in the intervals ia .. ib - 1
        return ia // c + 1, (ib - 1) // c + 1

    def frame_steps(self) -> dict:
        """Every step (counted from the friction switch) the deck dumps a frame at, and its
        theta: one per history interval, and inside ``fine_chunks`` one per ``n_h / per`` steps
        (of which the collector keeps the protocol's history rows)."""
        n_h, _, n_int, _ = self.turning_plan()
        p = self.g.protocol
        h = p.history_dtheta
        out = {k * n_h: (k * h if k < n_int else p.theta_end) for k in range(n_int + 1)}
        chunks = self.fine_chunks()
        if chunks:
            per, c = p.history_fine[2], self.options.check_every
            for j in range((chunks[0] - 1) * c * per + 1, min(chunks[1] * c, n_int) * per):
                out.setdefault(j * (n_h // per), round(j * h / per, 12))
        return dict(sorted(out.items()))

    def dither_sigma(self) -> float:
        """``dither`` ulps of the largest disk coordinate in the engine frame, as a force."""
        if not self.options.dither:
            return 0.0
        x = np.abs(self.frame.to_lig(self.g.start_positions())).max() * 1.05
        return self.options.dither * math.ulp(x) * self.g.units.m / self.dt() ** 2

    def wall_nodes(self, wall):
        """Mesh nodes along a wall (model frame): squares of side 2a with edges at s = k + 1/4
        (contacts at integer s stay well inside one triangle)."""
        t, n, foot = self.g.wall_dirs(wall)
        s = np.arange(-1.75, self.g.scene.L + 0.25 + 1e-9, 1.0) * self.g.D
        return foot + s[:, None] * t
