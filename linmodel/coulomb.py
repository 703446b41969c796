"""Coulomb friction (eq. (14)): the limit, the check, the slip update, the ratio to the limit and
the onset of slip. Every stepper, the history and the DEM side use these functions."""
from __future__ import annotations

import math

import numpy as np

# A DEM contact counts as at its Coulomb limit once |F_t| >= (1 - AT_LIMIT) mu F_n: LIGGGHTS'
# normal dashpot enters its cap, so a sliding contact reads 0.999998-1.000000 (YADE: 1 exactly).
AT_LIMIT = 1e-5


def coulomb_limit(N: np.ndarray, mu: float, kt: float) -> np.ndarray:
    """Largest admissible ``|T|``: ``max(-mu N, 0) / k_t`` (a contact in tension carries no T)."""
    return np.maximum(-mu * N, 0.0) / kt


def broken_contacts(N: np.ndarray, T: np.ndarray, sgn: np.ndarray, mu: float, kt: float):
    """eq. (14) on the contacts where it fails, as indices: ``(loc, T_new, dPsi)`` with ``loc`` the
    contacts where ``k_t |T| > -mu N``, ``T_new = sign(T) max(-mu N, 0)/k_t`` there and
    ``dPsi = sgn (T_new - T)`` (T depends on Psi as ``T = ... + sgn Psi``, eqs. (6)-(7)).

    The sparse form is the rule itself; the fast stepper calls it on its candidate contacts
    every step, so it touches only the broken ones."""
    lim = coulomb_limit(N, mu, kt)
    loc = np.flatnonzero(np.abs(T) > lim)
    T_new = np.copysign(lim[loc], T[loc])
    return loc, T_new, sgn[loc] * (T_new - T[loc])


def slip_update(N: np.ndarray, T: np.ndarray, sgn: np.ndarray, mu: float, kt: float):
    """eq. (14) on every contact: ``(broken, dPsi, T_new)`` as full arrays (``dPsi`` zero off the
    broken contacts), from ``broken_contacts``."""
    loc, Tn, d = broken_contacts(N, T, sgn, mu, kt)
    broken = np.zeros(T.shape, bool)
    broken[loc] = True
    T_new = np.array(T, dtype=float, copy=True)
    T_new[loc] = Tn
    dPsi = np.zeros(T.shape)
    dPsi[loc] = d
    return broken, dPsi, T_new


def coulomb_violation(N: np.ndarray, T: np.ndarray, mu: float, kt: float) -> float:
    """Largest ``k_t |T| + mu N`` over contacts with a positive value (0 when Coulomb holds)."""
    v = kt * np.abs(T) - np.maximum(-mu * N, 0.0)
    return float(max(v.max(initial=0.0), 0.0))


def coulomb_ratio(N: np.ndarray, T: np.ndarray, mu: float, kt: float) -> np.ndarray:
    """``k_t |T| / (-mu N)``, the tangential force over its Coulomb limit (1 at the limit), for
    the model and for DEM (``N = -F_n``, ``k_t T = F_t``). Where the limit is 0 (tension, an
    opened contact or ``mu = 0``) it is 0 if ``T = 0`` and infinite otherwise."""
    lim = np.maximum(-mu * np.asarray(N, float), 0.0)
    t = kt * np.abs(np.asarray(T, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(lim > 0, t / np.where(lim > 0, lim, 1.0), np.where(t > 0, np.inf, 0.0))


def onset_per_contact(N0: np.ndarray, N1: np.ndarray, T1: np.ndarray, mu: float, kt: float,
                      loadable: np.ndarray | None = None) -> np.ndarray:
    """Wall angle at which each contact would first break if nothing slipped before it.

    Before any slip the response is linear: ``N = N0 + theta N1``, ``T = theta T1`` (``T0 = 0``
    by the initial state). eq. (14) fails once ``theta (k_t |T1| + mu N1) > -mu N0``. Contacts
    already in tension at theta = 0 get 0; contacts that never break get ``inf``, and so do the
    contacts outside ``loadable`` (``Operators.loadable``: along a fixed wall ``N0 = 0`` is
    prescribed, not a tension, and eq. (14) is not checked there).
    """
    slope = kt * np.abs(T1) + mu * N1
    # a slope at the round-off of the linear response is no slope: the contact never breaks
    # (at L = 2 every response vanishes analytically and round-off gave onsets of 1e16)
    noise = 1e-12 * max(1.0, float(np.abs(N0).max(initial=0.0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        th = np.where(slope > noise, -mu * N0 / slope, np.inf)
    th = np.where(N0 >= 0, 0.0, th)
    th = np.maximum(th, 0.0)
    if loadable is not None:
        th = np.where(loadable, th, np.inf)
    return th


def onset_from_ratio_history(theta, max_ratio, tol: float = AT_LIMIT) -> float | None:
    """Onset of slip from a history of the largest Coulomb ratio: the first theta at which it
    reaches 1 (to ``tol``), None if it never does.

    Before the onset the ratio grows linearly in theta, so the crossing is extrapolated from the
    last two rows below it (and kept between the rows around it)."""
    r = np.asarray(max_ratio, float)
    th = np.asarray(theta, float)
    hit = np.flatnonzero(r >= 1 - tol)
    if hit.size == 0:
        return None
    k = hit[0]
    if k < 2:
        return float(th[k])
    slope = (r[k - 1] - r[k - 2]) / (th[k - 1] - th[k - 2])
    est = th[k - 1] + (1 - r[k - 1]) / slope if slope > 0 else th[k]
    return float(min(max(est, th[k - 1]), th[k]))


# the robust onset: the wall angle at which this share of the first slip's row has slipped
ROBUST_SHARE = 0.1


def first_slip_row(lat, onset_contact: int) -> np.ndarray:
    """The row of the first slip: the contacts of the first contact's direction at its depth below
    the free surface (at the paper's scenes, the surface row of eta contacts)."""
    depth = lat.depth()
    return (depth == depth[onset_contact]) & (lat.is_eta == lat.is_eta[onset_contact])


def robust_count(row: np.ndarray) -> int:
    """How many contacts of the first slip's row make the robust onset: ``ROBUST_SHARE`` of them.
    Unlike the first contact's onset, which is the earliest of many nearly equal values (each
    side's noise picks its earliest), this count is a quantile of the row."""
    return max(1, math.ceil(ROBUST_SHARE * int(np.asarray(row).sum())))
