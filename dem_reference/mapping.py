"""DEM contacts and bodies mapped onto the model's variables and units.

``N`` from the normal force (negative in compression), ``T`` from the tangential force along
``xi_perp`` / ``eta_perp`` divided by ``k_t``, ``U, V, Phi`` from the body displacements and
rotations relative to the settled state, and the slip ``Psi - Psi0`` as the geometric
tangential displacement of eqs. (6)-(7) since friction was switched on minus the elastic part
``T`` (all in units of ``m g``, ``m g / k_n``, ``2a``).
"""
from __future__ import annotations

import numpy as np

from linmodel.lattice import oblique_components


def dem_q(bodies, bodies0, scene) -> np.ndarray:
    """Model unknowns ``q = [U, V, Phi]`` (change since the settled state) from two body tables
    in linmodel's site order: ``U = xi . du``, ``V = eta . du`` (eq. (1))."""
    d = np.column_stack([bodies["ux"].to_numpy() - bodies0["ux"].to_numpy(),
                         bodies["uy"].to_numpy() - bodies0["uy"].to_numpy()])
    U, V = oblique_components(d, scene.a0)
    return np.concatenate([U, V, bodies["Phi"].to_numpy() - bodies0["Phi"].to_numpy()])


def dem_fields(run, theta: float, ops, bodies0=None) -> dict:
    """The DEM state at ``theta`` in the model's contact order.

    Returns ``N``, ``T``, ``dPsi`` (``Psi - Psi0``), ``present`` (False where the contact has
    opened: its force and shear history are gone, and its dPsi is set to 0), ``q``.
    eqs. (6)-(7): ``T = B_T q + sgn Psi``, so since friction was switched on (``T = 0``)
    ``Psi - Psi0 = sgn (T - B_T dq)``.
    """
    nc = ops.lat.n_contacts
    c = run.contacts(theta).iloc[:nc]
    N = -c["Fn"].to_numpy()
    T = c["Ft"].to_numpy() / ops.scene.kt
    present = c["present"].to_numpy(bool)
    b0 = run.bodies(0.0) if bodies0 is None else bodies0
    q = dem_q(run.bodies(theta), b0, ops.scene)
    dPsi = ops.sgn * (T - ops.BT @ q)
    # an opened contact has lost its history; a fixed wall's prescribed contacts carry no slip
    dPsi = np.where(present & ops.loadable, dPsi, 0.0)
    return dict(N=N, T=T, dPsi=dPsi, present=present, q=q)
