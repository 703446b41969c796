"""Physical units of the DEM scenes and their conversion to the model's rescaled units.

The model (paper, Sec. 2) measures length in ``2a``, force in ``m g``, displacements (and
``2a Phi``, ``2a Psi``) in ``m g / k_n`` and the wall angle as
``theta = 2a k_n (alpha - alpha0) / (m g)``. A DEM engine needs dimensional numbers; we
pick ``2a = 1``, ``m = 1``, ``g = 1`` and ``k_n = 1e9``, so forces are already in ``m g``.

Why so stiff: the prestress of the heavily loaded wall rows adds a geometric stiffness of
relative size ``|N| m g / (k_n 2a)`` that the linear model does not have; it must be small
against the model's own forces, and round-off (positions of ~100 diameters against
displacements of ``m g / k_n``) must stay harmless. The measurements: docs/dem_protocol.md.
"""
from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Units:
    """DEM units: disk diameter ``2a``, mass ``m``, gravity ``g``, normal stiffness ``kn``."""

    diameter: float = 1.0
    m: float = 1.0
    g: float = 1.0
    kn: float = 1.0e9

    @property
    def a(self) -> float:
        return 0.5 * self.diameter

    @property
    def force(self) -> float:
        """The model's force unit ``m g`` in DEM units."""
        return self.m * self.g

    @property
    def displacement(self) -> float:
        """The model's displacement unit ``m g / k_n`` in DEM lengths."""
        return self.m * self.g / self.kn

    @property
    def t0(self) -> float:
        """Elastic time scale ``sqrt(m / k_n)``: what makes a wall rate slow or fast."""
        return math.sqrt(self.m / self.kn)

    # --- theta <-> wall angle ---------------------------------------------------------------
    def theta_from_angle(self, dalpha: float) -> float:
        """``theta = 2a k_n (alpha - alpha0) / (m g)`` for an opening ``dalpha`` in rad."""
        return self.diameter * self.kn * dalpha / (self.m * self.g)

    def angle_from_theta(self, theta: float) -> float:
        """Wall opening ``alpha - alpha0`` in rad for the model's ``theta``."""
        return theta * self.m * self.g / (self.diameter * self.kn)

    def theta_rate(self, omega: float) -> float:
        """Theta per DEM time unit for a wall angular rate ``omega`` (rad per time unit)."""
        return self.theta_from_angle(omega)

    def theta_per_t0(self, omega: float) -> float:
        """Dimensionless rate: theta per elastic time ``sqrt(m/k_n)``; comparable across k_n."""
        return self.theta_rate(omega) * self.t0

    def rotation_to_model(self, rot):
        """A rotation angle in rad as the model's ``Phi`` (``2a Phi`` in ``m g / k_n``)."""
        return rot * self.diameter / self.displacement

    def rate_for(self, theta_per_t0: float) -> float:
        """Wall angular rate (rad per time unit) giving ``theta_per_t0`` theta per ``sqrt(m/k_n)``."""
        return self.angle_from_theta(theta_per_t0) / self.t0

    def max_overlap_fraction(self, max_force_mg: float) -> float:
        """Overlap of a disk contact carrying ``max_force_mg`` (in m g), as a fraction of ``2a``."""
        return max_force_mg * self.force / self.kn / self.diameter

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Units":
        return cls(**d)


DEFAULT_UNITS = Units()
