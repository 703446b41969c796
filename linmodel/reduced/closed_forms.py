"""Sec. 4: the reduced equations in the limit of small tangential interactions
(``k_t ~ eps^2``, ``mu ~ eps``), and the closed-form results derived from them.

These are small pure functions; the tests hold the full lattice model against them.
"""
from __future__ import annotations

import numpy as np


def mu_prime(mu: float, kt: float) -> float:
    """eq. (26): ``mu' = sqrt(2 / k_t) mu``, the one parameter of the reduced problem."""
    return float(np.sqrt(2.0 / kt) * mu)





def uniform_shear_onset(scene) -> float:
    """Onset of slip in the reduced model under uniform shear ``v'_i = -theta i``.

    eq. (25) with ``psi = 0`` gives ``N'^0 + theta <= 0``; the least compressed eta contact is
    the one just below the free surface, ``N^0_eta = -g_eta`` (one particle above it, Sec. 4:
    ``N^0_eta = -g_eta (L - 1 - i - j)``), so ``theta_c = 2 mu g_eta / k_t``.
    """
    return 2.0 * scene.mu * scene.g_eta / scene.kt


def beta_c(mup: float) -> float:
    """Slope of the most unstable straight zones (after eq. (33)): ``(sqrt(1 + mu'^2) - 1)/mu'``."""
    return float((np.sqrt(1.0 + mup**2) - 1.0) / mup)


def stability_threshold(beta, mup: float):
    """eq. (33) as an upper threshold on ``delta psi / <delta psi>`` for ``0 < beta < mu'``:
    ``(1 + mu' beta) / (beta (mu' - beta))``; its minimum over beta is ``1 / beta_c^2`` (eq. (34))."""
    beta = np.asarray(beta, float)
    return (1.0 + mup * beta) / (beta * (mup - beta))


def unstable_range(ratio: float, mup: float):
    """eq. (33) solved for beta: the slopes ``(beta_-, beta_+)`` at which a perturbation of
    peak/mean ``ratio`` is above the threshold (``R beta (mu' - beta) > 1 + mu' beta``), or None
    below eq. (34)'s minimum ``1/beta_c^2``."""
    a, b = ratio, mup * (ratio - 1.0)
    disc = b * b - 4.0 * a
    if disc < 0:
        return None
    r = float(np.sqrt(disc))
    return (b - r) / (2 * a), (b + r) / (2 * a)


def band_gain(beta, mup: float):
    """eqs. (31)-(32) for a 1-d perturbation ``delta psi(xi - beta eta')`` in eq. (27): the drive it
    makes, ``nu . delta E' = G (delta psi - <delta psi>)``, with ``G = (1 + mu' beta) / (1 + beta^2)``;
    eq. (33)'s threshold is ``G / (G - 1)``. Above it a loop that changes the slip by the whole
    violation (eq. (27)'s update, v' held) multiplies the peak by about G per iteration; one that
    holds the rotations, as the full loop holds Phi, by about ``(1 + G) / 2``: at fixed phi a slip
    moves ``T = phi + psi`` (eq. (16)) twice as far as with phi relaxed (eq. (22)), so the update
    makes half the slip, and the next equilibrium gives half of it back to the violation."""
    beta = np.asarray(beta, float)
    return (1.0 + mup * beta) / (1.0 + beta**2)


def zone_field(xi, etap, K: float = 1.0):
    """eq. (29): the 'electric field' ``E' = (K / 2 pi r'^2)(-eta', xi)`` of a semi-infinite straight
    zone ``psi = K delta(xi) Theta(eta')`` in the long-wavelength limit (eq. (27))."""
    xi, etap = np.asarray(xi, float), np.asarray(etap, float)
    r2 = xi**2 + etap**2
    return K / (2 * np.pi * r2) * np.stack([-etap, xi])
