"""How a DEM scene is driven: settling, friction switch, wall rotation, outputs, safety bounds.

All rates are wall angular velocities in rad per DEM time unit (see ``units``). What makes
a rate slow is theta per elastic time ``sqrt(m / k_n)``: with the default units
(``k_n = 1e9``, ``m = g = 2a = 1``) ``RATE_T0 = 1e-3`` theta per ``sqrt(m/k_n)`` is
``3.16e-8`` rad per time unit (``Units.rate_for`` converts). A protocol's default ``rate``
follows its own ``units``; a rate given explicitly is in rad per time unit, so change ``units``
and such rates together.
"""
from __future__ import annotations

import dataclasses
import math

from linmodel.infra import InputError, is_real

from .units import DEFAULT_UNITS, Units

RATE_T0 = 1e-3  # theta per sqrt(m/kn) (benchmarks/results/yade_rate_L30.csv, liggghts_rate_L30.csv)


class ProtocolError(InputError):
    """A protocol parameter outside its allowed range."""


@dataclasses.dataclass(frozen=True)
class Protocol:
    """Parameters of one DEM run of a scene (everything the Scene does not say).

    settle_tol      stop settling once the engine's unbalanced force is below this
    rate            wall angular rate (rad per time unit) where contacts slide; ``None``:
                    ``RATE_T0`` in this protocol's ``units`` (``units.rate_for(RATE_T0)``)
    rate_elastic    faster rate used while every contact is below ``elastic_ratio`` of its
                    Coulomb limit (the state is then linear, so speed costs no accuracy);
                    ``None``: ``rate`` throughout
    elastic_ratio   max ``|F_t|/(mu F_n)`` below which ``rate_elastic`` applies
    rate_fast       past the onset, the rate between slip events: while no contact is within
                    ``near_limit`` of its Coulomb limit (contacts at it, sliding, excluded) and
                    the unbalanced force is below ``event_unbalanced``; ``None``: ``rate``
                    throughout the sliding phase. Off by default: past the onset some contacts
                    are always near their limit, so there are no quiet spells to go fast in
                    (docs/dem_protocol.md)
    near_limit      the band below the Coulomb limit that makes a contact "near" (slow down)
    event_unbalanced  unbalanced force above which a slip event is under way (slow down)
    control_t0      how often (in elastic times ``sqrt(m/k_n)``) the rate control looks at the state
    relax_unbalanced  at every snapshot angle hold the wall until the unbalanced force is below
                    this (meant to take the snapshot in the relaxed state, free of the elastic
                    lag of the driving); ``None``: no hold. Off by default: stopping and
                    restarting a wall much stiffer than the disks rings the packing, which light
                    damping keeps (docs/dem_protocol.md)
    relax_max_t0    the longest such hold, in elastic times
    kw_rigid        wall stiffness in ``k_n`` used when ``scene.kw`` is None (rigid model walls;
                    the default reproduces the rigid model's onset, docs/dem_protocol.md)
    include_diagonal  keep the (i+1,j)-(i,j+1) pairs (the paper says they do not matter)
    theta_end       last theta of the rotation
    snapshots       theta values with a full snapshot (theta = 0, the settled state, is always written)
    history_dtheta  theta spacing of the history
    history_fine    ``(theta_from, theta_to, per)``: between these two multiples of
                    ``history_dtheta`` a history row every ``history_dtheta / per`` (the onsets
                    are read off the history, and a contact reaches its limit between two rows);
                    ``()``: none
    dt_safety       time step as a fraction of a Gershgorin bound of the critical step
    max_unbalanced  fail if ``unbalancedForce()`` exceeds this while the wall turns (stable
                    runs at L = 30 and 100 stay below 3.3e-3, median 3e-4 to 8e-4)
    max_kinetic     fail if the kinetic energy per particle exceeds this (in m g 2a), anywhere
                    (stable runs: below 1e-11 while turning; a blow-up catcher)
    settle_max_t0   give up settling after this many elastic times ``sqrt(m/k_n)``
    settle_start    ``'lattice'`` (undeformed) or ``'model'`` (the linear model's frictionless
                    equilibrium, skipping the slow soft modes of the normal-spring lattice)
    start_jitter    each disk starts off its start by a normal random offset of this standard
                    deviation per coordinate, in the displacement unit ``m g / k_n`` (the same
                    offsets for every engine: ``Geometry.start_jitter``); 0 places them exactly.
                    The round-off variant of an engine's uncertainty (``Engine.uncertainty_variants``)
    units           the DEM's physical units
    """

    settle_tol: float = 1e-5
    rate: float | None = None
    rate_elastic: float | None = None
    elastic_ratio: float = 0.9
    rate_fast: float | None = None
    near_limit: float = 0.03
    event_unbalanced: float | None = None
    control_t0: float = 20.0
    relax_unbalanced: float | None = None
    relax_max_t0: float = 2000.0
    kw_rigid: float = 100.0
    include_diagonal: bool = False
    theta_end: float = 20.0
    snapshots: tuple = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
    history_dtheta: float = 0.02
    history_fine: tuple = ()
    dt_safety: float = 0.8
    max_unbalanced: float = 0.05
    max_kinetic: float = 1e-3
    settle_max_t0: float = 30000.0
    settle_start: str = "lattice"
    start_jitter: float = 0.0
    units: Units = DEFAULT_UNITS

    def __post_init__(self):
        try:
            snaps = tuple(sorted({round(float(t), 12) for t in self.snapshots}))
        except (TypeError, ValueError):
            raise ProtocolError(f"snapshots must be numbers, got {self.snapshots!r}") from None
        object.__setattr__(self, "snapshots", snaps)
        if isinstance(self.units, dict):
            object.__setattr__(self, "units", Units.from_dict(self.units))
        if self.rate is None:  # the default rate in the protocol's own units, whatever their k_n
            object.__setattr__(self, "rate", self.units.rate_for(RATE_T0))

        def positive(name):
            v = getattr(self, name)
            if not (is_real(v) and v > 0):
                raise ProtocolError(f"{name} must be a finite number > 0, got {v!r}")

        for name in ("settle_tol", "rate", "kw_rigid", "history_dtheta", "dt_safety",
                     "max_unbalanced", "max_kinetic", "settle_max_t0", "control_t0",
                     "relax_max_t0"):
            positive(name)
        for name in ("rate_elastic", "rate_fast", "event_unbalanced", "relax_unbalanced"):
            if getattr(self, name) is not None:
                positive(name)
        if not (is_real(self.near_limit) and 0.0 < self.near_limit < 1.0):
            raise ProtocolError(f"near_limit must be in (0, 1), got {self.near_limit!r}")
        if self.settle_start not in ("lattice", "model"):
            raise ProtocolError(f"settle_start must be 'lattice' or 'model', got {self.settle_start!r}")
        if not (is_real(self.start_jitter) and 0.0 <= self.start_jitter <= 1.0):
            raise ProtocolError(f"start_jitter must be a number in [0, 1] (units of m g / k_n), got {self.start_jitter!r}")
        if not (is_real(self.elastic_ratio) and 0.0 < self.elastic_ratio < 1.0):
            raise ProtocolError(f"elastic_ratio must be in (0, 1), got {self.elastic_ratio}")
        if not (is_real(self.theta_end) and self.theta_end >= 0):
            raise ProtocolError(f"theta_end must be >= 0, got {self.theta_end}")
        bad = [t for t in snaps if not (math.isfinite(t) and 0 <= t <= self.theta_end)]
        if bad:
            raise ProtocolError(f"snapshots {bad} outside [0, theta_end = {self.theta_end}]")
        object.__setattr__(self, "history_fine", self._checked_fine())

    def _checked_fine(self) -> tuple:
        fine = self.history_fine
        if fine is None or len(fine) == 0:
            return ()
        try:
            a, b, per = fine
            a, b = float(a), float(b)
        except (TypeError, ValueError):
            raise ProtocolError(f"history_fine must be (theta_from, theta_to, per), got {fine!r}") from None
        if not (is_real(per) and float(per) == int(per) and int(per) >= 2):
            raise ProtocolError(f"history_fine's per must be a whole number >= 2, got {per!r}")
        h = self.history_dtheta
        off = [t for t in (a, b) if not (math.isfinite(t) and abs(t / h - round(t / h)) <= 1e-9)]
        if off:
            raise ProtocolError(f"history_fine's ends {off} are not multiples of history_dtheta = {h}")
        if not (0 <= a < b <= self.theta_end + 1e-12):
            raise ProtocolError(f"history_fine needs 0 <= theta_from < theta_to <= theta_end = {self.theta_end}, "
                                f"got {a:g}, {b:g}")
        return (round(a, 12), round(b, 12), int(per))

    def history_thetas(self) -> tuple:
        """Every theta > 0 with a history row: each multiple of ``history_dtheta`` up to
        ``theta_end``, and the finer rows of ``history_fine`` (snapshots and ``theta_end`` are
        rows too, the engines add them)."""
        h = self.history_dtheta
        ts = {round(k * h, 12) for k in range(1, int(math.floor(self.theta_end / h + 1e-9)) + 1)}
        if self.history_fine:
            a, b, per = self.history_fine
            ts |= {round(j * h / per, 12) for j in range(round(a / h * per) + 1, round(b / h * per))}
        return tuple(sorted(t for t in ts if 0 < t <= self.theta_end + 1e-12))

    def kw_for(self, scene) -> float:
        """Wall stiffness in units of ``k_n`` for ``scene`` (its own, or the rigid-wall proxy)."""
        return float(scene.kw) if scene.kw is not None else float(self.kw_rigid)

    def snapshot_thetas(self) -> tuple:
        """All snapshot thetas, the settled state (0) included."""
        return tuple(sorted(set((0.0,) + self.snapshots)))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["snapshots"] = list(self.snapshots)
        d["history_fine"] = list(self.history_fine)
        if d["start_jitter"] == 0.0:
            # the exact start: left out so that every run made before the field keeps its cache key
            del d["start_jitter"]
        return d

    def replace(self, **kw) -> "Protocol":
        return dataclasses.replace(self, **kw)


MODEL_START_ABOVE_L = 40
# The elastic lag grows with the system (its slowest mode), so the wall slows with L above this
# (docs/dem_protocol.md)
RATE_FULL_UP_TO_L = 50
# The settling stops at a relative unbalanced force while the soft modes of the normal-spring
# lattice still relax, and what is left of them grows with L: at the default settle_tol YADE's
# pre-onset T is 0.2-0.3% off the model at L = 30 and 0.81% at L = 100, 0.33% at 3e-6
# (benchmarks/results/dem_settle_ladder_L100.csv, docs/dem_protocol.md)
SETTLE_TOL_FULL_UP_TO_L = 30


# LIGGGHTS' settling stops on its own check (the mean net force, the settling drag among it,
# read every settle_chunk steps): settled to the protocol's settle_tol, the remainder it leaves is
# locked into the shear springs when friction is switched on, an offset of T that the turn does
# not remove; a hundredth of it removes most, a tighter one is below LIGGGHTS' floor at L = 100
# (benchmarks/results/dem_settled_offset_L100.csv, docs/dem_protocol.md). Below L = 30 the floor
# rises (at L = 10 the settling stalls several times above 1e-7 and fails): the factor is
# loosened as (30 / L)^2 there, and never above the protocol's own tolerance.
LIGGGHTS_SETTLE_FACTOR = 0.01
LIGGGHTS_SETTLE_FULL_FROM_L = 30


def liggghts_settle_tol(L: int, settle_tol: float = Protocol.settle_tol) -> float:
    """LIGGGHTS' settle_tol at size L: ``LIGGGHTS_SETTLE_FACTOR`` of the protocol's from L = 30 up
    (1e-7 from the default), that times (30 / L)^2 below it (9e-7 at L = 10), at most the
    protocol's; three digits as ``settle_tol_for``."""
    factor = min(1.0, LIGGGHTS_SETTLE_FACTOR * max(1.0, (LIGGGHTS_SETTLE_FULL_FROM_L / float(L)) ** 2))
    return float(f"{float(settle_tol) * factor:.3g}")


def settle_tol_for(L: int, settle_tol: float = Protocol.settle_tol) -> float:
    """``settle_tol`` tightened as ``30 / L`` above L = 30 (3e-6 at L = 100 from the default
    1e-5): the settled state's remainder then stays near L = 30's. Three digits, so that the
    value (part of every run's cache key) reads as written."""
    return float(f"{float(settle_tol) * min(1.0, SETTLE_TOL_FULL_UP_TO_L / float(L)):.3g}")


# The comparison's history is finer around the model's first onset, this share of it either
# side, with this many rows per history_dtheta: between rows 0.02 apart a first contact's onset
# is known to a row (4% of Fig. 4's onset; docs/dem_protocol.md)
ONSET_WINDOW = 0.1
ONSET_ROWS_PER = 10


def history_fine_around(onset, protocol: Protocol, share: float = ONSET_WINDOW, per: int = ONSET_ROWS_PER) -> tuple:
    """``history_fine`` with a row every ``history_dtheta / per`` from ``1 - share`` to
    ``1 + share`` of ``onset`` (rounded out to multiples of ``history_dtheta``, within
    ``[0, theta_end]``); ``()`` without an onset before ``theta_end``."""
    h, end = protocol.history_dtheta, protocol.theta_end
    if onset is None or not math.isfinite(onset) or not 0 < onset < end:
        return ()
    a = max(0.0, math.floor((1 - share) * onset / h + 1e-9) * h)
    b = min(math.floor(end / h + 1e-9) * h, math.ceil((1 + share) * onset / h - 1e-9) * h)
    return (round(a, 12), round(b, 12), int(per)) if b > a else ()


def default_protocol(scene=None, **overrides) -> Protocol:
    """The default protocol, with the wall rate (``RATE_T0``, slowed as ``50 / L`` above
    L = 50) and the settling start chosen for the scene's size: from the
    undeformed lattice up to L = 40 (an independent check of the model's initial state), from
    the model's frictionless equilibrium above (the soft modes of the normal-spring lattice
    settle as 1/t; docs/dem_protocol.md)."""
    if scene is not None and "settle_start" not in overrides and scene.L > MODEL_START_ABOVE_L:
        overrides["settle_start"] = "model"
    if scene is not None and "rate" not in overrides:
        units = overrides.get("units", DEFAULT_UNITS)
        overrides["rate"] = units.rate_for(RATE_T0 * min(1.0, RATE_FULL_UP_TO_L / scene.L))
    return Protocol(**overrides)
