"""Sec. 4 as a solver: the paper's quasi-static loop on the reduced equations
(``linmodel.reduced.operators``), its snapshots and history, and the fields mapped back onto the
lattice's contacts so that a reduced run and a full run compare field by field."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..infra import finite
from ..lattice import make_lattice
from ..record import RunOutcome
from ..scene import RUN, Scene, SceneError
from .operators import (
    ReducedGrid,
    ReducedOperators,
    project_null_phi,
    reduced_grid,
    reduced_operators,
    reduced_slip_update,
)


@dataclass
class ReducedSnapshot:
    theta: float
    v_prime: np.ndarray
    phi: np.ndarray | None
    psi_eta: np.ndarray  # after this step's update (fine eta contacts)
    slipped: np.ndarray
    two_T: np.ndarray  # after the update
    capacity: np.ndarray


@dataclass(kw_only=True)
class ReducedResult(RunOutcome):
    """A run of the reduced equations: ``RunOutcome`` with its grid and operators."""

    grid: ReducedGrid
    ops: ReducedOperators

    def psi_eta(self, theta: float) -> np.ndarray:
        """psi_eta per lattice eta contact, in the full model's order of eta contacts
        (``lat.is_eta``): the mean over the contact's fine sub-contacts."""
        return lattice_average(self.grid, self.state(theta).psi_eta)

    def snapshot(self, theta: float):
        """``(contacts, sites)`` DataFrames on the lattice, named like the full model's tables:
        contacts ``i, j, dir, N, T, psi_eta, slipped, tension`` (eta contacts; N and T in the full
        model's units), sites ``i, j, v_prime, V, phi``."""
        s = self.state(theta)
        g = self.grid
        sc = self.scene
        lat = make_lattice(sc.L)
        ci, cj = lat.contact_ij()
        e = lat.is_eta
        dv = self.ops.Dv @ _y(self.ops, s)
        N = lattice_average(g, g.N0_eta + math.sqrt(sc.kt / 2) * dv)
        T = lattice_average(g, 0.5 * s.two_T)
        slipped = lattice_average(g, s.slipped.astype(float)) > 0
        contacts = pd.DataFrame({"i": ci[e], "j": cj[e], "dir": "eta", "N": N, "T": T,
                                 "psi_eta": lattice_average(g, s.psi_eta), "slipped": slipped, "tension": N > 0})
        on_site = g.node_m % g.refine == 0
        nd = np.nonzero(on_site & (g.node_m // g.refine <= sc.L - 1 - g.node_i))[0]
        sites = pd.DataFrame({"i": g.node_i[nd], "j": g.node_m[nd] // g.refine, "v_prime": s.v_prime[nd],
                              "V": math.sin(sc.a0) * s.v_prime[nd]})
        if s.phi is not None:
            sites["phi"] = s.phi[nd]
        return contacts, sites.sort_values(["j", "i"]).reset_index(drop=True)


def _y(ops, s):
    return np.concatenate([s.v_prime, s.phi]) if s.phi is not None else s.v_prime


def lattice_average(grid: ReducedGrid, values: np.ndarray) -> np.ndarray:
    """Fine eta-contact values averaged onto the lattice's eta contacts, in the full model's
    contact order (lower site row-major in j then i, as linmodel.lattice numbers them)."""
    lat = make_lattice(grid.scene.L)
    ci, cj = lat.contact_ij()
    e = lat.is_eta
    key = -np.ones((grid.scene.L, grid.scene.L), dtype=np.int64)
    key[ci[e], cj[e]] = np.arange(int(e.sum()))
    k = grid.ec_j >= 0
    tgt = key[grid.ec_i[k], grid.ec_j[k]]
    out = np.zeros(int(e.sum()))
    np.add.at(out, tgt, np.asarray(values, float)[k])
    return out / grid.refine


def reduced_onset(ro: ReducedOperators):
    """Exact onset before any slip: the state is ``theta y1`` (psi = 0), so contact c breaks at
    ``theta_c = -N'^0 / (|2 T1| + mu' dv1/deta')`` (uniform shear gives ``-N'^0``, Sec. 4)."""
    y1 = ro.solve(1.0, np.zeros(ro.grid.ec_lo.size))
    slope = np.abs(ro.two_T(y1, 0.0)) + ro.grid.mu_p * (ro.Dv @ y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        th = np.where(slope > 0, -ro.grid.N0p / slope, np.inf)
    th = np.where(ro.grid.N0p >= 0, 0.0, th)
    return np.maximum(th, 0.0), y1


def simulate_reduced(scene: Scene, theta_end: float, dtheta: float, snapshots=(), refine: int = 1,
                     form: str = "eq24", N0: str = "full",
                     history_dtheta: float = RUN.history_dtheta) -> ReducedResult:
    """The paper's loop on the reduced equations, mu' its only material parameter: (1)
    equilibrium (eq. (24), or 27), (2) Coulomb check and update (eq. (25), or 27), (3) theta += dtheta.
    Nothing slips before the exact onset, so the loop starts two steps below it."""
    t0 = time.perf_counter()
    theta_end, dtheta = finite("theta_end", theta_end), finite("dtheta", dtheta)
    if dtheta <= 0:
        raise SceneError(f"dtheta must be > 0, got {dtheta}")
    if theta_end < 0:
        raise SceneError(f"theta_end must be >= 0, got {theta_end}")
    if theta_end / dtheta > 5e7:
        raise SceneError(f"theta_end / dtheta must be <= 5e7 steps, got {theta_end / dtheta:.3g}")
    snapshots = sorted(float(s) for s in snapshots)
    for s in snapshots:
        if not (math.isfinite(s) and 0 <= s <= theta_end + 1e-12):
            raise SceneError(f"snapshots must lie in [0, theta_end = {theta_end}], got {s}")
    grid = reduced_grid(scene, refine, N0)
    ro = reduced_operators(grid, form)
    ne = grid.ec_lo.size
    th_c, y1 = reduced_onset(ro)
    onset_exact = float(th_c.min())
    K = int(math.floor(theta_end / dtheta + 1e-9))
    snap_k = {min(int(round(s / dtheta)), K): s for s in snapshots}
    hist_every = max(1, int(round(history_dtheta / dtheta)))
    k_start = K + 1 if onset_exact > (K + 1) * dtheta else max(0, int(math.floor(onset_exact / dtheta)) - 2)
    psi = np.zeros(ne)
    snaps, rows = {}, []
    onset = None
    ever = np.zeros(ne, bool)

    def keep(k, y, psi, broken):
        th = k * dtheta
        v, ph = ro.split(y)
        t2, cap = ro.two_T(y, psi), ro.capacity(y)
        if k % hist_every == 0 or k == K:
            rows.append(dict(theta=th, n_slipping=int(broken.sum()), n_slipped_total=int(ever.sum()),
                             total_slip=float(np.abs(psi).sum() / grid.refine), n_tension=int((cap < 0).sum()),
                             n_positive_T=int((t2 > 0).sum())))
        if k in snap_k:
            snaps[th] = ReducedSnapshot(theta=th, v_prime=v.copy(), phi=None if ph is None else project_null_phi(grid, ph),
                                        psi_eta=psi.copy(), slipped=broken.copy(), two_T=t2, capacity=cap)

    none = np.zeros(ne, bool)
    for k in sorted(set(list(range(0, min(k_start, K + 1), hist_every)) + [kk for kk in snap_k if kk < k_start]
                        + ([K] if k_start > K else []))):
        keep(k, k * dtheta * y1, psi, none)
    for k in range(k_start, K + 1):
        y = ro.solve(k * dtheta, psi)
        broken, psi = reduced_slip_update(ro, y, psi)
        if broken.any():
            ever |= broken
            if onset is None:
                onset = k * dtheta
        keep(k, y, psi, broken)
    hist = pd.DataFrame(rows).drop_duplicates("theta", keep="last").sort_values("theta").reset_index(drop=True)
    summary = dict(scene=scene.to_dict(), form=form, refine=grid.refine, N0=N0,
                   mu_prime=grid.mu_p, dtheta=dtheta, theta_end=K * dtheta,
                   onset_theta=None if onset is None else round(onset, 12), onset_theta_exact=onset_exact,
                   n_nodes=grid.n_nodes, n_eta_contacts=ne, solves=ro.n_solves,
                   n_tension_end=int(hist["n_tension"].iloc[-1]) if len(hist) else 0,
                   n_positive_T_end=int(hist["n_positive_T"].iloc[-1]) if len(hist) else 0,
                   wall_seconds=time.perf_counter() - t0, snapshots=sorted(snaps))
    return ReducedResult(scene=scene, grid=grid, ops=ro, onset_theta=summary["onset_theta"],
                         onset_theta_exact=onset_exact, summary=summary, history=hist, snapshots=snaps)
