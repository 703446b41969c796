"""Sec. 4 of the paper: the reduced equations in the limit of small tangential interactions
(``k_t ~ eps^2``, ``mu ~ eps``).

``closed_forms``  the paper's closed-form results (eqs. (25)-(26) and (29)-(34))
``operators``     the reduced equations (eqs. (22)-(25), (27)) on the scene's triangle
``solver``        the paper's loop on them
``checks``        the full lattice model measured against them (docs/reduced_model.md)
``cli``           ``python -m linmodel reduced``
"""
from .closed_forms import (
           band_gain,
           beta_c,
           mu_prime,
           stability_threshold,
           uniform_shear_onset,
           unstable_range,
           zone_field,
)

__all__ = ["band_gain", "beta_c", "mu_prime", "stability_threshold", "uniform_shear_onset", "unstable_range",
           "zone_field"]
