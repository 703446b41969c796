"""Where each disk starts, relative to its lattice site: the protocol's start (the lattice or the
model's frictionless state, ``Geometry``) and its jitter (``Protocol.start_jitter``), the same
offsets for every engine. Not in ``geometry``: that module's text is part of every run's cache
key (it turns results back into the model's frame), and the start is already in each engine's
inputs."""
from __future__ import annotations

import numpy as np

from .geometry import Geometry

JITTER_SEED = 1


def start_jitter(g: Geometry) -> np.ndarray:
    """Each disk's offset from its start (DEM lengths, shape (n, 2)): normal, of standard
    deviation ``protocol.start_jitter`` displacement units per coordinate, seed ``JITTER_SEED``;
    zeros without jitter. A thousandth of ``m g / k_n`` is about 1e-12 of a diameter: tens of
    ulp of a coordinate at L = 100, far below any force the model resolves, and enough to set
    the DEM's late chaos on another path."""
    n = g.scene.n_sites
    if g.protocol.start_jitter == 0.0:
        return np.zeros((n, 2))
    rng = np.random.default_rng(JITTER_SEED)
    return rng.standard_normal((n, 2)) * g.protocol.start_jitter * g.units.displacement


def start_offsets(g: Geometry) -> np.ndarray:
    """Where each disk starts relative to its lattice site (DEM lengths, shape (n, 2)): the
    model's frictionless equilibrium or nothing (``settle_start``), plus the jitter."""
    base = g.start_displacements() if g.protocol.settle_start == "model" else np.zeros((g.scene.n_sites, 2))
    return base + start_jitter(g)


def start_positions(g: Geometry) -> np.ndarray:
    """Where the disks are placed (DEM lengths): ``Geometry.start_positions`` off by the jitter."""
    return g.start_positions() + start_jitter(g)
