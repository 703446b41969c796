"""The scene: one immutable description of a V-container experiment, shared by the
lattice model (`linmodel`) and the DEM side (`dem_reference`), so the two cannot drift apart.

Conventions (docs/conventions.md):

* ``xi = (1, 0)``, ``eta = (cos alpha0, sin alpha0)``; inward normals ``xi_perp = (0, 1)``,
  ``eta_perp = (sin alpha0, -cos alpha0)``.
* Site ``(i, j)`` with ``i, j >= 0, i + j <= L - 1`` sits at ``x_ij = i xi + j eta`` (``2a = 1``).
* Gravity ``g = -g_xi xi - g_eta eta``, ``|g| = 1``, with
  ``g_xi = sin(alpha0/2 - phi_g)/sin alpha0`` and ``g_eta = sin(alpha0/2 + phi_g)/sin alpha0``.
* Rescaled units: length ``2a``, force ``m g``, displacement ``m g / k_n``, ``k_t`` in ``k_n``.
"""
from __future__ import annotations

import dataclasses
import math

from .infra import InputError, finite, integer

WALL_BCS = ("sliding", "fixed")
ROTATING = ("xi", "eta")
# Largest stiffness ratios the factorized solve keeps within its residual bound (relative 1e-9);
# stiffer walls are the rigid walls (kw=None), k_t above k_n is no granular material
KT_MAX = 100.0
KW_MAX = 1e6


# A scene or run parameter outside its allowed range (the message names it and the range): the
# project's one kind of bad input, raised by the shared validators of linmodel.infra
SceneError = InputError


@dataclasses.dataclass(frozen=True)
class Scene:
    """Parameters of one V-container scene, in the paper's rescaled units.

    L        number of particles along a wall (``L (L+1)/2`` particles), ``L >= 2``
    mu       Coulomb friction coefficient between particles, ``mu >= 0``
    kt       tangential spring constant ``k_t`` in units of ``k_n``, ``kt > 0``
    alpha0   initial opening angle of the V in degrees, ``10 < alpha0 < 170``
    phig     tilt ``phi_g`` of the bisector from gravity in degrees, ``|phi_g| < alpha0/2``
             (so both walls carry load)
    walls    ``'sliding'`` (frictionless walls, the paper's) or ``'fixed'`` (a wall particle's
             centre moves with the wall point it touches, its rotation is free; the contacts
             along a wall then carry no force, ``linmodel.operators.prescribed_contacts``)
    rotating which wall turns: ``'xi'`` (clockwise, the paper's) or ``'eta'`` (counter-clockwise)
    kw       wall stiffness in units of ``k_n``; ``None`` is the paper's rigid wall
    """

    L: int = 30
    mu: float = 0.5
    kt: float = 0.1
    alpha0: float = 60.0
    phig: float = -15.0
    walls: str = "sliding"
    rotating: str = "xi"
    kw: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "L", integer("L", self.L, 2))
        for name in ("mu", "kt", "alpha0", "phig"):
            object.__setattr__(self, name, finite(name, getattr(self, name)))
        if self.mu < 0:
            raise SceneError(f"mu must be >= 0, got {self.mu}")
        if not 0 < self.kt <= KT_MAX:
            raise SceneError(f"kt must be in (0, {KT_MAX:g}] (in units of k_n; beyond it the stiffness matrix "
                             f"is too ill-conditioned to solve), got {self.kt}")
        if not 10.0 < self.alpha0 < 170.0:
            raise SceneError(
                f"alpha0 must be in (10, 170) degrees (the lattice degenerates outside), got {self.alpha0}"
            )
        if not abs(self.phig) < self.alpha0 / 2:
            raise SceneError(
                f"phig must satisfy |phig| < alpha0/2 = {self.alpha0 / 2} degrees "
                f"(gravity must point into the V), got {self.phig}"
            )
        if self.walls not in WALL_BCS:
            raise SceneError(f"walls must be one of {WALL_BCS}, got {self.walls!r}")
        if self.walls == "fixed" and self.L < 3:
            raise SceneError(f"walls='fixed' needs L >= 3 (at L = {self.L} every particle is a wall particle)")
        if self.rotating not in ROTATING:
            raise SceneError(f"rotating must be one of {ROTATING}, got {self.rotating!r}")
        if self.kw is not None:
            kw = finite("kw", self.kw)
            if not 0 < kw <= KW_MAX:
                raise SceneError(f"kw must be in (0, {KW_MAX:g}] (in units of k_n) or None for rigid walls, got {kw}")
            if self.walls != "sliding":
                raise SceneError("kw (elastic walls) requires walls='sliding': DEM walls are frictionless")
            object.__setattr__(self, "kw", kw)

    # --- geometry -------------------------------------------------------------------------
    @property
    def a0(self) -> float:
        """alpha0 in radians."""
        return math.radians(self.alpha0)

    @property
    def xi(self):
        return (1.0, 0.0)

    @property
    def eta(self):
        return (math.cos(self.a0), math.sin(self.a0))

    @property
    def xi_perp(self):
        return (0.0, 1.0)

    @property
    def eta_perp(self):
        return (math.sin(self.a0), -math.cos(self.a0))

    @property
    def g_xi(self) -> float:
        return math.sin(self.a0 / 2 - math.radians(self.phig)) / math.sin(self.a0)

    @property
    def g_eta(self) -> float:
        return math.sin(self.a0 / 2 + math.radians(self.phig)) / math.sin(self.a0)

    @property
    def gravity(self):
        """Cartesian gravity vector, ``|g| = 1``."""
        ang = self.a0 / 2 + math.radians(self.phig)
        return (-math.cos(ang), -math.sin(ang))

    @property
    def n_sites(self) -> int:
        return self.L * (self.L + 1) // 2

    @property
    def rigid_walls(self) -> bool:
        return self.kw is None

    def mirrored(self) -> "Scene":
        """The same scene reflected about the bisector: the other wall turns, phi_g negated."""
        return dataclasses.replace(
            self, phig=-self.phig, rotating="eta" if self.rotating == "xi" else "xi"
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class RunDefaults:
    """What a run does when nothing else is asked: the one home of these numbers, read by every
    CLI, the driver, the sweep and the figures (the paper's step and last angle, Sec. 3)."""

    theta_end: float = 20.0  # the paper's snapshots of Figs. 3 and 4
    dtheta: float = 1e-4  # the paper's step
    history_dtheta: float = 0.05  # theta between history rows
    reduced_dtheta: float = 1e-3  # Sec. 4's reduced loop (docs/reduced_model.md: its step convergence)
    paper_L: int = 100  # the paper's scene size: the model CLI's and the figures' default


RUN = RunDefaults()


def paper_scene(mu: float = 0.5, L: int = RUN.paper_L) -> Scene:
    """The scene of Figs. 3 (mu = 0.5) and 4 (mu = 0.1): L = 100, k_t = 0.1, alpha0 = 60, phi_g = -15."""
    return Scene(L=L, mu=mu, kt=0.1, alpha0=60.0, phig=-15.0)
