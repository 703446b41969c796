"""Coulomb friction (eq. 14): the check, the slip update, and the exact onset of slip."""
from __future__ import annotations

import numpy as np


def coulomb_limit(N: np.ndarray, mu: float, kt: float) -> np.ndarray:
    """Largest admissible ``|T|``: ``max(-mu N, 0) / k_t`` (a contact in tension carries no T)."""
    return np.maximum(-mu * N, 0.0) / kt


def slip_update(N: np.ndarray, T: np.ndarray, sgn: np.ndarray, mu: float, kt: float):
    """Eq. 14: where ``k_t |T| > -mu N``, change Psi so that ``T = sign(T) max(-mu N, 0)/k_t``.

    Returns ``(broken, dPsi, T_new)``; ``dPsi`` is zero off the broken contacts. ``T`` depends
    on Psi as ``T = ... + sgn Psi`` (eqs. 6-7), so the needed change is ``sgn (T_new - T)``.
    """
    lim = coulomb_limit(N, mu, kt)
    broken = np.abs(T) > lim
    T_new = np.where(broken, np.sign(T) * lim, T)
    dPsi = sgn * (T_new - T)
    return broken, dPsi, T_new


def coulomb_violation(N: np.ndarray, T: np.ndarray, mu: float, kt: float) -> float:
    """Largest ``k_t |T| + mu N`` over contacts with a positive value (0 when Coulomb holds)."""
    v = kt * np.abs(T) - np.maximum(-mu * N, 0.0)
    return float(max(v.max(initial=0.0), 0.0))


def onset_per_contact(N0: np.ndarray, N1: np.ndarray, T1: np.ndarray, mu: float, kt: float) -> np.ndarray:
    """Wall angle at which each contact would first break if nothing slipped before it.

    Before any slip the response is linear: ``N = N0 + theta N1``, ``T = theta T1`` (``T0 = 0``
    by the initial state). Eq. 14 fails once ``theta (k_t |T1| + mu N1) > -mu N0``. Contacts
    already in tension at theta = 0 get 0; contacts that never break get ``inf``.
    """
    slope = kt * np.abs(T1) + mu * N1
    with np.errstate(divide="ignore", invalid="ignore"):
        th = np.where(slope > 0, -mu * N0 / slope, np.inf)
    th = np.where(N0 >= 0, 0.0, th)
    return np.maximum(th, 0.0)
