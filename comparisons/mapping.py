"""The model's and the DEM's states as the same dict of plain arrays (N, T, dPsi, present, q):
the DEM side is ``dem_reference.mapping`` (DEM forces and motions in the model's variables)."""
from __future__ import annotations

import numpy as np

from dem_reference.mapping import dem_fields, dem_q

__all__ = ["dem_fields", "dem_q", "model_fields"]


def model_fields(res, theta: float) -> dict:
    """The dict of ``dem_reference.mapping.dem_fields`` for a ``linmodel`` result's snapshot."""
    s = res.state(theta)
    return dict(N=s.N, T=s.T, dPsi=s.Psi - res.Psi0, present=np.ones_like(s.N, bool), q=s.q)
