"""What the LIGGGHTS side chooses where YADE uses Cundall's local damping: dashpots, drag, the
dither of the displacement rounding, MPI processes (why each, measured: docs/dem_protocol.md)."""
from __future__ import annotations

import dataclasses

from ..options import EngineOptions, RequestError, between, fraction, non_negative, open_interval, option, whole


class DeckError(RequestError):
    """A scene or protocol the LIGGGHTS deck cannot represent."""


@dataclasses.dataclass(frozen=True)
class LiggghtsOptions(EngineOptions):
    """LIGGGHTS' own options (see the deck module's doc for how they enter the deck)."""

    zeta: float = option(0.3, "normal dashpot damping as a fraction of critical, per contact (walls too)",
                         fraction("dashpot fraction of critical"))
    zeta_t: float = option(0.0, "tangential dashpot, same units (0: LIGGGHTS adds it only while a contact sticks, "
                                "and its local compute re-evaluates the law at the end of the step, so a sliding "
                                "contact can read |F_t| > mu F_n)", fraction("dashpot fraction of critical"))
    viscous_settle: float = option(0.02, "global drag while settling, in units of sqrt(k_n / m) (per mass)",
                                   non_negative)
    viscous_turn: float = option(0.002, "global drag while the wall turns, same units", non_negative)
    settle_chunk: int = option(2000, "steps between checks of the settling criterion", whole(1))
    check_every: int = option(10, "history intervals between stability checks while turning", whole(1))
    skin: float = option(0.2, "neighbour skin in units of 2a", open_interval(0.0, 0.5, "diameters"))
    np: int = option(1, "MPI processes (1: a serial run, an isolated MPI singleton)", whole(1, "MPI processes"),
                     aliases=("--np",))
    dither: float = option(0.25, "a random force per disk and step while the wall turns, this many ulps of the "
                                 "largest coordinate (times m / dt^2), so that the rounding of x += v dt is not "
                                 "systematic at slow rates (0: none)", between(0.0, 4.0, "ulps"))
