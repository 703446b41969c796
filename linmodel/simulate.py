"""``simulate``: the paper's quasi-static wall rotation from theta = 0 to theta_end.

Nothing is stepped before the first slip: until then the state is linear in theta
(``q = q^0 + theta q^1``), so the exact onset and every earlier snapshot follow in closed form
and the loop starts two steps below the onset (those steps change nothing in the paper loop
either). Snapshots and history are written to ``out`` as soon as they are known.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import io
from .coulomb import coulomb_violation, onset_per_contact
from .graded import check_grading, graded_grid
from .equilibrium import initial_state, linear_response, site_force_operator, wall_reactions, wall_torque
from .observables import contact_table, site_table
from .operators import build_operators
from .progress import Progress
from .scene import Scene, SceneError, _finite
from .solver import LinearSolver
from .stepping import FastStepper, StepContext, step_at

METHODS = ("fast", "direct", "cg", "graded")
FAST_MIN_STEPS_PER_SYNC = 6


@dataclass
class Snapshot:
    theta: float
    q: np.ndarray
    N: np.ndarray
    T: np.ndarray
    Psi: np.ndarray  # after this step's slip update
    slipped: np.ndarray  # broken in this step
    Psi_eq: np.ndarray  # slips at which q is the equilibrium (before the update)


@dataclass
class Result:
    scene: Scene
    ops: object
    Psi0: np.ndarray
    onset_theta: float | None
    onset_theta_exact: float
    summary: dict
    history: pd.DataFrame
    snapshots: dict = field(default_factory=dict)

    def _snap(self, theta: float) -> Snapshot:
        if not self.snapshots:
            raise KeyError("this run stored no snapshots (pass snapshots=[...])")
        key = min(self.snapshots, key=lambda t: abs(t - theta))
        # the uniform grid maps a snapshot to its nearest step; the graded grid lands on it exactly
        grid_tol = 0.0 if self.summary.get("method") == "graded" else 0.5 * self.summary["dtheta"]
        if abs(key - theta) > 1e-9 * max(1.0, abs(theta)) + grid_tol:
            raise KeyError(f"no snapshot at theta = {theta}; stored: {sorted(self.snapshots)}")
        return self.snapshots[key]

    def snapshot(self, theta: float, stress: bool = True):
        """``(contacts, sites)`` DataFrames at the stored snapshot nearest ``theta``."""
        s = self._snap(theta)
        return (contact_table(self.ops, s.N, s.T, s.Psi, self.Psi0, s.slipped),
                site_table(self.ops, s.q, s.N, s.T, s.theta, stress=stress))

    def state(self, theta: float) -> Snapshot:
        return self._snap(theta)


def _check_run(theta_end, dtheta, snapshots, method, solver, grading=0.05, dtheta_min=1e-4):
    theta_end, dtheta = _finite("theta_end", theta_end), _finite("dtheta", dtheta)
    if dtheta <= 0:
        raise SceneError(f"dtheta must be > 0, got {dtheta}")
    if method == "graded":
        check_grading(dtheta, grading, dtheta_min)
    if theta_end < 0:
        raise SceneError(f"theta_end must be >= 0, got {theta_end}")
    if theta_end / dtheta > 5e7:
        raise SceneError(f"theta_end / dtheta must be <= 5e7 steps, got {theta_end / dtheta:.3g}")
    for s in snapshots:
        if not (math.isfinite(s) and 0 <= s <= theta_end + 1e-12):
            raise SceneError(f"snapshots must lie in [0, theta_end = {theta_end}], got {s}")
    if method not in METHODS:
        raise SceneError(f"method must be one of {METHODS}, got {method!r}")
    if solver not in ("splu", "cholmod"):
        raise SceneError(f"solver must be 'splu' or 'cholmod', got {solver!r}")


def simulate(scene: Scene, theta_end: float = 20.0, dtheta: float = 1e-4, snapshots=(),
             method: str = "fast", solver: str = "splu", out=None, progress: bool | None = False,
             history_dtheta: float = 0.05, skip_to_onset: bool = True, stress: bool = True,
             psi0_perturbation: float = 0.0, seed: int = 0, grading: float = 0.05,
             dtheta_min: float = 1e-4) -> Result:
    """Rotate the wall from 0 to ``theta_end`` in steps of ``dtheta`` (the paper's loop).

    method     'fast' (incremental, certified; default), 'direct' (one factorized solve per
               step), 'cg' (the paper's CG to 1e-6, warm-started), or 'graded': the same loop
               on a graded grid (linmodel.graded): steps of ``dtheta`` between outputs, shrinking
               as ``grading`` x distance (down to ``dtheta_min``) toward each snapshot and
               theta_end. Accurate at the snapshots in the deterministic window with far fewer
               solves; history rows between snapshots carry the coarse steps' error.
    snapshots  theta values (mapped to the nearest step) at which full fields are kept
    out        folder for summary.json, history.csv and one folder per snapshot
    psi0_perturbation  relative random change of Psi^0 (round-off ensembles; 0 = exact)
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"scene must be a linmodel.Scene, got {type(scene).__name__}")
    snapshots = sorted(float(s) for s in snapshots)
    _check_run(theta_end, dtheta, snapshots, method, solver, grading, dtheta_min)
    t_start = time.perf_counter()
    out = Path(out) if out is not None else None

    ops = build_operators(scene)
    lat, nc = ops.lat, ops.lat.n_contacts
    st = initial_state(ops)
    Psi0 = st.Psi0.copy()
    if psi0_perturbation:
        Psi0 *= 1.0 + psi0_perturbation * np.random.default_rng(seed).standard_normal(nc)
    lin = LinearSolver(ops.K, "splu" if method == "cg" else solver)
    q1 = linear_response(ops, lin.solve)
    N1, T1 = ops.BN @ q1, ops.BT @ q1
    th_c = onset_per_contact(st.N0, N1, T1, scene.mu, scene.kt)
    c_on = int(np.argmin(th_c))
    onset_exact = float(th_c[c_on])

    K = int(math.floor(theta_end / dtheta + 1e-9))
    snap_k = {int(round(s / dtheta)): s for s in snapshots}
    snap_k = {min(k, K): s for k, s in snap_k.items()}
    hist_every = max(1, int(round(history_dtheta / dtheta)))
    if skip_to_onset:
        k_start = K + 1 if onset_exact > K * dtheta + dtheta else max(0, int(math.floor(onset_exact / dtheta)) - 2)
    else:
        k_start = 0

    A = site_force_operator(ops)
    hist_rows = []
    snaps: dict = {}
    rec = dict(onset_theta=None, onset_broken=None, slipped_ever=np.zeros(nc, bool), last_broken=0,
               coulomb=0.0, steps=0)
    prog = Progress(theta_end, enabled=progress)

    def observe(theta, hist, snap, q, N, T, Psi, broken_idx, Psi_eq):
        if hist or snap:
            Rx, Re = wall_reactions(ops, N, T, q=q, theta=theta, A=A)
            lim = np.maximum(-scene.mu * N, 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(lim > 0, scene.kt * np.abs(T) / lim, np.where(T != 0, np.inf, 0.0))
            dpsi = np.abs(Psi - Psi0)
            hist_rows.append(dict(theta=theta, n_slipping=int(len(broken_idx)),
                                  n_slipped_total=int(rec["slipped_ever"].sum()),
                                  n_tension=int((N > 0).sum()), total_slip=float(dpsi.sum()),
                                  eta_slip=float(dpsi[lat.is_eta].sum()),
                                  max_ratio=float(ratio.max()), wall_torque=wall_torque(ops, Rx, Re)))
        if snap:
            slipped = np.zeros(nc, bool)
            slipped[broken_idx] = True
            s = Snapshot(theta=theta, q=q.copy(), N=N.copy(), T=T.copy(), Psi=Psi.copy(), slipped=slipped,
                         Psi_eq=Psi_eq.copy())
            snaps[theta] = s
            if out is not None:
                _write_snapshot(out, ops, s, Psi0, stress)
                io.write_csv(out / "history.csv", pd.DataFrame(hist_rows))

    def on_theta(theta, info, hist, snap):
        broken = info["broken"]
        rec["steps"] += 1
        if len(broken):
            rec["slipped_ever"][broken] = True
            if rec["onset_theta"] is None:
                rec["onset_theta"] = theta
                rec["onset_broken"] = np.asarray(broken).copy()
        rec["last_broken"] = len(broken)
        if info["exact"]:
            rec["coulomb"] = max(rec["coulomb"], coulomb_violation(info["N"], info["T"], scene.mu, scene.kt))
            observe(theta, hist, snap, info["q"], info["N"], info["T"], info["Psi"], broken, info["Psi_eq"])
        prog.update(theta, rec["steps"], len(broken))

    def on_step(k, info):  # the uniform grid theta_k = k dtheta
        on_theta(k * dtheta, info, k % hist_every == 0 or k == K, k in snap_k)

    graded = method == "graded"
    if graded:  # starts at the exact onset: nothing before it can change
        start = onset_exact if skip_to_onset else 0.0

    # --- before the loop: closed form (linear in theta, Psi = Psi^0)
    if graded:
        end = min(start, theta_end)
        pre = {i * history_dtheta: True for i in range(int(math.floor(end / history_dtheta + 1e-9)) + 1)
               if i * history_dtheta < start}
        pre.update({s: False for s in snapshots if s < start and s not in pre})
        if start > theta_end:
            pre.setdefault(theta_end, True)
        pre_thetas = [(th, pre[th], th in snapshots) for th in sorted(pre)]
    else:
        pre_thetas = [(k * dtheta, k % hist_every == 0 or k == K, k in snap_k) for k in sorted(set(
            list(range(0, min(k_start, K + 1), hist_every)) + [kk for kk in snap_k if kk < k_start]
            + ([K] if k_start > K else [])))]
    for th, hist, snap in pre_thetas:
        q = st.q0 + th * q1
        N = st.N0 + th * N1
        T = ops.BT @ q + ops.sgn * Psi0
        observe(th, hist, snap, q, N, T, Psi0, np.zeros(0, np.int64), Psi0)

    Psi = Psi0.copy()
    stepper = None
    ctx = StepContext(ops, lin if method != "cg" else LinearSolver(ops.K, "cg"), dtheta)
    # the fast stepper pays for itself over many steps per sync. bench_ladder.csv: at 12 steps per
    # sync (dtheta 4e-3) it wins at L = 30 and 100; at 6 (8e-3) it wins at L = 30 (0.40 s against
    # 0.83 s) and loses at L = 100 (7.0 s against 5.1 s); at 5 and fewer the direct loop runs
    stepper_kind = "fast" if method == "fast" and hist_every >= FAST_MIN_STEPS_PER_SYNC else (
        "direct" if method == "fast" else method)
    def direct_loop(points, Psi):
        """One solve and eq. 14's update per point ``(theta, history row?, snapshot?)``."""
        for th, hist, snap in points:
            Psi_eq = Psi
            q, N, T, broken, Psi = step_at(ctx, th, Psi)
            on_theta(th, dict(exact=True, q=q, N=N, T=T, broken=np.nonzero(broken)[0], Psi=Psi, Psi_eq=Psi_eq),
                     hist, snap)
        return Psi

    n_grid = 0
    if graded and start <= theta_end:
        # one dtheta_min step off the onset, so the stepped onset is within dtheta_min of the exact one
        first = start + dtheta_min if start > 0 and start + dtheta_min < theta_end else start
        grid = graded_grid(first, list(snapshots) + [theta_end], dtheta, grading, dtheta_min)
        if first > start:
            grid = np.r_[start, grid]
        n_grid = grid.size
        # a history row at the first step past each multiple of history_dtheta (the closed form
        # wrote those below start), and at the end
        crossed = np.floor(grid / history_dtheta + 1e-9)
        hist = np.r_[grid[0] >= math.ceil(start / history_dtheta - 1e-9) * history_dtheta - 1e-12,
                     crossed[1:] > crossed[:-1]]
        hist[-1] = True
        snapset = set(snapshots)
        Psi = direct_loop(((float(th), bool(h), float(th) in snapset) for th, h in zip(grid, hist)), Psi)
    elif not graded and k_start <= K:
        if stepper_kind == "fast":
            stepper = FastStepper(ctx, np.concatenate([N1, T1]), sync_every=hist_every)
            Psi = stepper.run(k_start, K, Psi, on_step, must_sync=snap_k.keys())
        else:
            Psi = direct_loop(((ctx.theta(k), k % hist_every == 0 or k == K, k in snap_k)
                               for k in range(k_start, K + 1)), Psi)
    prog.close()

    hist = pd.DataFrame(hist_rows).drop_duplicates("theta", keep="last").sort_values("theta").reset_index(drop=True)
    ci, cj = lat.contact_ij()
    summary = dict(
        scene=scene.to_dict(), method=method, stepper=stepper_kind, solver=ctx.solver.method, dtheta=dtheta,
        theta_end=theta_end if graded else K * dtheta,
        onset_theta=None if rec["onset_theta"] is None else round(rec["onset_theta"], 12),
        onset_theta_exact=onset_exact if math.isfinite(onset_exact) else None,
        onset_contact=dict(i=int(ci[c_on]), j=int(cj[c_on]), dir="eta" if lat.is_eta[c_on] else "xi",
                           depth=int(lat.L - 1 - ci[c_on] - cj[c_on])),
        n_slipping_last_step=int(rec["last_broken"]),
        n_slipped_total=int(rec["slipped_ever"].sum()),
        n_tension_end=int(hist["n_tension"].iloc[-1]) if len(hist) else 0,
        total_slip_end=float(hist["total_slip"].iloc[-1]) if len(hist) else 0.0,
        steps=n_grid if graded else K + 1, steps_computed=rec["steps"],
        solves=lin.n_solves + (ctx.solver.n_solves if ctx.solver is not lin else 0),
        max_equilibrium_residual=max(lin.max_residual, ctx.solver.max_residual),
        max_coulomb_violation=rec["coulomb"],
        wall_seconds=time.perf_counter() - t_start,
        snapshots=sorted(snaps),
    )
    if stepper is not None:
        summary.update(fast_syncs=stepper.n_syncs, fast_rollbacks=stepper.n_rollbacks,
                       fast_max_drift=stepper.max_drift, fast_response_columns=stepper.cache.n,
                       fast_candidates_max=stepper.candidates_max)
    if graded:
        summary.update(grading=grading, dtheta_min=dtheta_min)
    if psi0_perturbation:
        summary.update(psi0_perturbation=psi0_perturbation, seed=seed)
    res = Result(scene=scene, ops=ops, Psi0=Psi0, onset_theta=summary["onset_theta"],
                 onset_theta_exact=onset_exact, summary=summary, history=hist, snapshots=snaps)
    if out is not None:
        io.write_csv(out / "history.csv", hist)
        io.write_json(out / "summary.json", summary)
    return res


def snapshot_dir(out: Path, theta: float) -> Path:
    return Path(out) / f"theta_{theta:.4f}"


def _write_snapshot(out: Path, ops, s: Snapshot, Psi0, stress: bool):
    d = snapshot_dir(out, s.theta)
    contacts = contact_table(ops, s.N, s.T, s.Psi, Psi0, s.slipped)
    sites = site_table(ops, s.q, s.N, s.T, s.theta, stress=stress)
    io.write_csv(d / "contacts.csv", contacts)
    io.write_csv(d / "sites.csv", sites)
    io.write_npz(d / "state.npz", theta=s.theta, q=s.q, N=s.N, T=s.T, Psi=s.Psi, Psi0=Psi0, slipped=s.slipped)
