"""The V-container in the DEM's units, for every engine: sites and their reference positions,
the walls (tangent, inward normal, pivot, sense of rotation), the stable time step's bound, and
the linear model's settled state that large scenes start from (one build of the model's
operators per run)."""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from linmodel.coulomb import first_slip_row, onset_per_contact
from linmodel.equilibrium import initial_state, linear_response, wall_reactions
from linmodel.lattice import cartesian_displacement
from linmodel.memory import check_memory
from linmodel.operators import build_operators
from linmodel.scene import Scene
from linmodel.solver import LinearSolver

from .protocol import Protocol


def rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Scene and protocol seen in DEM lengths (model frame: particle (0,0) at the origin)."""

    scene: Scene
    protocol: Protocol

    def __post_init__(self):
        # every engine's inputs start from this geometry, which builds the model's frictionless
        # state: a scene too large for it is refused here, before any allocation
        check_memory(self.scene)

    @property
    def units(self):
        return self.protocol.units

    @functools.cached_property
    def a(self) -> float:
        """The disk radius."""
        return self.units.a

    @functools.cached_property
    def D(self) -> float:
        """The disk diameter (the model's length unit 2a)."""
        return self.units.diameter

    @functools.cached_property
    def sites(self) -> np.ndarray:
        """``(i, j)`` per disk in linmodel.lattice order (j outer, i inner), shape (n, 2)."""
        L = self.scene.L
        return np.array([(i, j) for j in range(L) for i in range(L - j)], dtype=np.int64).reshape(-1, 2)

    def ref_positions(self) -> np.ndarray:
        xi, eta = np.array(self.scene.xi), np.array(self.scene.eta)
        ij = self.sites.astype(float)
        return self.D * (ij[:, :1] * xi + ij[:, 1:] * eta)

    def wall_dirs(self, wall: str):
        """(tangent, inward normal, foot of particle (0,0) on the wall) of the 'xi' or 'eta' wall."""
        sc = self.scene
        t = np.array(sc.xi if wall == "xi" else sc.eta)
        n = np.array(sc.xi_perp if wall == "xi" else sc.eta_perp)
        return t, n, -self.a * n

    @property
    def pivot(self) -> np.ndarray:
        """The turning wall turns about the foot of particle (0,0) on it (the model's v'_i = -theta i)."""
        return self.wall_dirs(self.scene.rotating)[2]

    @property
    def spin(self) -> float:
        """+1: counter-clockwise. The V opens: the xi-wall turns clockwise, the eta-wall ccw."""
        return -1.0 if self.scene.rotating == "xi" else 1.0

    @property
    def rad_per_theta(self) -> float:
        return self.units.angle_from_theta(1.0)

    def wall_frame(self, alpha: float):
        """The turning wall's tangent and inward normal after an opening ``alpha`` (rad)."""
        t, n, _ = self.wall_dirs(self.scene.rotating)
        r = rotation(self.spin * alpha)
        return r @ t, r @ n

    def wall_normal(self, wall: str, alpha: float) -> np.ndarray:
        return self.wall_frame(alpha)[1] if wall == self.scene.rotating else self.wall_dirs(wall)[1]

    # --- material and time step -------------------------------------------------------------
    @property
    def kw(self) -> float:
        """Wall stiffness in units of k_n (the scene's, or the rigid-wall proxy)."""
        return self.protocol.kw_for(self.scene)

    @property
    def inertia(self) -> float:
        """Disk moment of inertia ``m a^2 / 2`` (both engines integrate disks, not spheres)."""
        return 0.5 * self.units.m * self.a ** 2

    def omega_max(self) -> float:
        """Gershgorin bound of the largest eigenfrequency: springs to other disks count twice,
        wall springs once, and the corner particle's two walls at alpha0 give
        ``kw (1 + |cos alpha0|)``; rotations couple through ``k_t`` at lever ``a``."""
        u, kt, kw = self.units, self.scene.kt, self.kw
        cd = 1.0 + kt + kt * self.a * math.sqrt(u.m / self.inertia)
        c0 = abs(math.cos(self.scene.a0))
        return math.sqrt(u.kn / u.m * max(2 * 4 * cd, 2 * 3 * cd + kw, 2 * 2 * cd + kw * (1 + c0)))

    # --- the linear model's frictionless state, walls as stiff as the DEM's --------------------
    @functools.cached_property
    def _model_start(self):

        # the model with the DEM's walls: elastic ones as stiff as the DEM's, or the fixed ones
        model = self.scene if self.scene.walls == "fixed" else dataclasses.replace(self.scene, kw=self.kw)
        ops = build_operators(model)
        st = initial_state(ops)
        return ops, st, wall_reactions(ops, st.N0, st.T0, st.q0, 0.0)

    @functools.cached_property
    def _onsets(self) -> np.ndarray:
        ops, st, _ = self._model_start
        q1 = linear_response(ops, LinearSolver(ops.K).solve)
        return onset_per_contact(st.N0, ops.BN @ q1, ops.BT @ q1, self.scene.mu, self.scene.kt, loadable=ops.loadable)

    @functools.cached_property
    def first_slip_row(self) -> np.ndarray:
        """The lattice contacts of the model's first slip's row (``linmodel.coulomb.first_slip_row``:
        the first contact's direction and depth), from the model with the DEM's walls: what the
        robust onset counts on both sides."""
        return first_slip_row(self._model_start[0].lat, int(np.argmin(self._onsets)))

    @property
    def model_onset(self) -> float:
        """The theta at which the model with the DEM's walls has its first contact at the
        Coulomb limit (its elastic response, eq. 14; inf: none)."""
        return float(np.min(self._onsets)) if self._onsets.size else float("inf")

    def start_displacements(self) -> np.ndarray:
        """Cartesian displacements (DEM lengths, shape (n, 2)) of the model's frictionless
        equilibrium: where large scenes start settling (it skips the soft, slowly settling modes
        of the normal-spring lattice; the DEM still settles to its own equilibrium)."""
        ops, st, _ = self._model_start
        n = ops.lat.n_sites
        return cartesian_displacement(st.q0[:n], st.q0[n:2 * n], self.scene.a0) * self.units.displacement

    def mean_contact_force(self) -> float:
        """Mean |force| over the model's settled contacts, walls included (in DEM force units):
        the scale of an engine's unbalanced-force criterion."""
        _, st, (Rx, Re) = self._model_start
        f = np.concatenate([np.abs(st.N0), np.abs(np.asarray(Rx)).ravel(), np.abs(np.asarray(Re)).ravel()])
        return float(f.mean()) * self.units.force

    def start_positions(self) -> np.ndarray:
        """Where the disks are placed: the lattice, or the model's settled state (protocol)."""
        pos = self.ref_positions()
        if self.protocol.settle_start == "model":
            pos = pos + self.start_displacements()
        return pos
