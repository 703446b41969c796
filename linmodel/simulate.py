"""``simulate``: the paper's quasi-static wall rotation from theta = 0 to theta_end.

Nothing is stepped before the first slip: until then the state is linear in theta
(``q = q^0 + theta q^1``), so the exact onset and every earlier snapshot follow in closed form
and the loop starts two steps below the onset (those steps change nothing in the paper loop
either). Snapshots and history are written to ``out`` as soon as they are known.
"""
from __future__ import annotations

import contextlib
import math
import numbers
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from . import infra, paraview
from .coulomb import first_slip_row, onset_per_contact
from .equilibrium import initial_state, linear_response
from .graded import check_grading, graded_grid
from .infra import finite
from .memory import check_memory
from .operators import build_operators, contact_angles
from .outdir import OutputFolder
from .progress import Progress
from .provenance import environment
from .record import Recorder
from .result import Result, load_run, snapshot_name
from .result import write_snapshot as _write_snapshot
from .scene import RUN, Scene, SceneError
from .solver import LinearSolver, SolverError, have_cholmod
from .steploop import choose_kernel
from .stepping import FastStepper, StepContext, step_at

METHODS = ("fast", "direct", "cg", "graded")
SOLVERS = ("splu", "cholmod")
# the fast stepper pays for itself over many steps per sync; below this many the direct loop
# runs (benchmarks/results/bench_ladder.csv, docs/dem_protocol.md)
FAST_MIN_STEPS_PER_SYNC = 6

__all__ = ["simulate", "load_run", "Result", "check_run", "METHODS", "SOLVERS", "snapshot_name"]


def _snapshot_list(snapshots):
    if isinstance(snapshots, (str, bytes)) or not hasattr(snapshots, "__iter__"):
        raise SceneError(f"snapshots must be a list of numbers, got {snapshots!r}")
    return sorted(finite("snapshots", s) for s in snapshots)


def check_run(theta_end, dtheta, snapshots, method, solver, grading=0.05, dtheta_min=1e-4,
              history_dtheta=RUN.history_dtheta, psi0_perturbation=0.0, seed=0, direction_perturbation=0.0):
    """The run parameters as numbers ``(theta_end, dtheta, snapshots)``, or a SceneError naming
    the one out of its range. The CLI and ``simulate`` check the same way, before any work."""
    theta_end, dtheta = finite("theta_end", theta_end), finite("dtheta", dtheta)
    snapshots = _snapshot_list(snapshots)
    if dtheta <= 0:
        raise SceneError(f"dtheta must be > 0, got {dtheta}")
    if method not in METHODS:
        raise SceneError(f"method must be one of {METHODS}, got {method!r}")
    if method == "graded":
        check_grading(dtheta, grading, dtheta_min)
    if theta_end < 0:
        raise SceneError(f"theta_end must be >= 0, got {theta_end}")
    if method != "graded" and theta_end > 0 and dtheta > theta_end:
        raise SceneError(f"dtheta must be <= theta_end = {theta_end} (the loop would not take a step), got {dtheta}")
    if theta_end / dtheta > 5e7:
        raise SceneError(f"theta_end / dtheta must be <= 5e7 steps, got {theta_end / dtheta:.3g}")
    for s in snapshots:
        if not 0 <= s <= theta_end + 1e-12:
            raise SceneError(f"snapshots must lie in [0, theta_end = {theta_end}], got {s}")
    if solver not in SOLVERS:
        raise SceneError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if solver == "cholmod" and not have_cholmod():
        raise SceneError("solver 'cholmod' needs scikit-sparse, which is not installed (make setup-cholmod); "
                         "use 'splu'")
    if finite("history_dtheta", history_dtheta) <= 0:
        raise SceneError(f"history_dtheta must be > 0, got {history_dtheta}")
    if finite("psi0_perturbation", psi0_perturbation) < 0:
        raise SceneError(f"psi0_perturbation must be >= 0, got {psi0_perturbation}")
    if not 0 <= finite("direction_perturbation", direction_perturbation) <= 1e-3:
        raise SceneError(f"direction_perturbation must be in [0, 1e-3] (radians: a turn of each contact's line), "
                         f"got {direction_perturbation}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise SceneError(f"seed must be an integer >= 0, got {seed!r}")
    return theta_end, dtheta, snapshots


@dataclass
class _Setup:
    """Everything built once per run: operators, initial state, solver, linear response, onset."""

    ops: object
    q0: np.ndarray
    N0: np.ndarray
    Psi0: np.ndarray
    lin: LinearSolver
    q1: np.ndarray
    N1: np.ndarray
    T1: np.ndarray
    onset_exact: float
    onset_contact: int


def _setup(scene, method, solver, psi0_perturbation, seed, direction_perturbation=0.0) -> _Setup:
    ops = build_operators(scene, contact_angles(scene.L * (scene.L - 1), direction_perturbation, seed))
    st = initial_state(ops)
    Psi0 = st.Psi0.copy()
    if psi0_perturbation:
        Psi0 *= 1.0 + psi0_perturbation * np.random.default_rng(seed).standard_normal(ops.lat.n_contacts)
    lin = LinearSolver(ops.K, "splu" if method == "cg" else solver)
    q1 = linear_response(ops, lin.solve)
    N1, T1 = ops.BN @ q1, ops.BT @ q1
    th_c = onset_per_contact(st.N0, N1, T1, scene.mu, scene.kt, loadable=ops.loadable)
    if np.isnan(th_c).any():  # argmin would pick a NaN as the first contact to break
        raise SolverError("the linear response has NaN entries: the equilibrium solve failed")
    c_on = int(np.argmin(th_c))
    return _Setup(ops, st.q0, st.N0, Psi0, lin, q1, N1, T1, float(th_c[c_on]), c_on)


def _closed_form(su: _Setup, rec: Recorder, points):
    """History rows and snapshots before the onset: linear in theta with ``Psi = Psi^0``."""
    ops = su.ops
    for th, hist, snap in points:
        q = su.q0 + th * su.q1
        N = su.N0 + th * su.N1
        T = ops.BT @ q + ops.sgn * su.Psi0
        rec.observe(th, hist, snap, q, N, T, su.Psi0, np.zeros(0, np.int64), su.Psi0)


def _direct_loop(ctx, rec: Recorder, points, Psi):
    """One solve and eq. (14)'s update per point ``(theta, history row?, snapshot?)``."""
    for th, hist, snap in points:
        Psi_eq = Psi
        q, N, T, broken, Psi = step_at(ctx, th, Psi)
        rec.step(th, dict(exact=True, q=q, N=N, T=T, broken=np.nonzero(broken)[0], Psi=Psi, Psi_eq=Psi_eq),
                 hist, snap)
    return Psi


@dataclass
class _UniformPlan:
    """The paper's grid ``theta_k = k dtheta``: which steps are history rows and snapshots."""

    dtheta: float
    K: int
    snap_k: dict
    hist_every: int
    k_start: int

    def is_hist(self, k):
        return k % self.hist_every == 0 or k == self.K

    def closed_form_points(self):
        ks = sorted(set(list(range(0, min(self.k_start, self.K + 1), self.hist_every))
                        + [kk for kk in self.snap_k if kk < self.k_start]
                        + ([self.K] if self.k_start > self.K else [])))
        return [(k * self.dtheta, self.is_hist(k), k in self.snap_k) for k in ks]


def _uniform_plan(theta_end, dtheta, snapshots, history_dtheta, onset_exact, skip_to_onset) -> _UniformPlan:
    K = int(math.floor(theta_end / dtheta + 1e-9))
    snap_k = {min(int(round(s / dtheta)), K): s for s in snapshots}
    hist_every = max(1, int(round(history_dtheta / dtheta)))
    if skip_to_onset:
        k_start = K + 1 if onset_exact > K * dtheta + dtheta else max(0, int(math.floor(onset_exact / dtheta)) - 2)
    else:
        k_start = 0
    return _UniformPlan(dtheta, K, snap_k, hist_every, k_start)


def _run_uniform(su, rec, ctx, plan: _UniformPlan, stepper_kind, kernel=None):
    """The paper loop on the uniform grid from ``k_start``; the fast stepper if it was chosen."""
    _closed_form(su, rec, plan.closed_form_points())
    Psi, stepper = su.Psi0.copy(), None
    if plan.k_start > plan.K:
        return Psi, stepper
    if stepper_kind == "fast":
        stepper = FastStepper(ctx, np.concatenate([su.N1, su.T1]), sync_every=plan.hist_every, kernel=kernel)
        every, K, snap_k, dtheta = plan.hist_every, plan.K, plan.snap_k, plan.dtheta  # once, not per step
        Psi = stepper.run(plan.k_start, plan.K, Psi,
                          lambda k, info: rec.step(k * dtheta, info, k % every == 0 or k == K, k in snap_k),
                          must_sync=plan.snap_k.keys())
    else:
        Psi = _direct_loop(ctx, rec, ((ctx.theta(k), plan.is_hist(k), k in plan.snap_k)
                                      for k in range(plan.k_start, plan.K + 1)), Psi)
    return Psi, stepper


def _run_graded(su, rec, ctx, theta_end, dtheta, snapshots, history_dtheta, grading, dtheta_min, skip_to_onset):
    """The paper loop on the graded grid (linmodel.graded), from the exact onset; the number of
    grid points stepped."""
    start = su.onset_exact if skip_to_onset else 0.0  # nothing before the onset can change
    end = min(start, theta_end)
    pre = {i * history_dtheta: True for i in range(int(math.floor(end / history_dtheta + 1e-9)) + 1)
           if i * history_dtheta < start}
    pre.update({s: False for s in snapshots if s < start and s not in pre})
    if start > theta_end:
        pre.setdefault(theta_end, True)
    _closed_form(su, rec, [(th, pre[th], th in snapshots) for th in sorted(pre)])
    if start > theta_end:
        return 0
    # one dtheta_min step off the onset, so the stepped onset is within dtheta_min of the exact one
    first = start + dtheta_min if start > 0 and start + dtheta_min < theta_end else start
    grid = graded_grid(first, list(snapshots) + [theta_end], dtheta, grading, dtheta_min)
    if first > start:
        grid = np.r_[start, grid]
    # a history row at the first step past each multiple of history_dtheta (the closed form
    # wrote those below start), and at the end
    crossed = np.floor(grid / history_dtheta + 1e-9)
    hist = np.r_[grid[0] >= math.ceil(start / history_dtheta - 1e-9) * history_dtheta - 1e-12,
                 crossed[1:] > crossed[:-1]]
    hist[-1] = True
    snapset = set(snapshots)
    _direct_loop(ctx, rec, ((float(th), bool(h), float(th) in snapset) for th, h in zip(grid, hist)),
                 su.Psi0.copy())
    return grid.size


def simulate(scene: Scene, theta_end: float = RUN.theta_end, dtheta: float = RUN.dtheta, snapshots=(),
             method: str = "fast", solver: str = "splu", out=None, progress: bool | None = False,
             history_dtheta: float = RUN.history_dtheta, skip_to_onset: bool = True, stress: bool = True,
             psi0_perturbation: float = 0.0, seed: int = 0, direction_perturbation: float = 0.0, grading: float = 0.05,
             dtheta_min: float = RUN.dtheta, overwrite: bool = False, force: bool = False,
             paraview: bool = True, kernel: str | None = None, threads: int | None = 1) -> Result:
    """Rotate the wall from 0 to ``theta_end`` in steps of ``dtheta`` (the paper's loop).

    method     'fast' (incremental, certified; default), 'direct' (one factorized solve per
               step), 'cg' (the paper's CG to 1e-6, warm-started), or 'graded': the same loop
               on a graded grid (linmodel.graded): steps of ``dtheta`` between outputs, shrinking
               as ``grading`` x distance (down to ``dtheta_min``) toward each snapshot and
               theta_end. Accurate at the snapshots in the deterministic window with far fewer
               solves; history rows between snapshots carry the coarse steps' error.
    snapshots  theta values (mapped to the nearest step) at which full fields are kept
    out        folder for summary.json, history.csv and one folder per snapshot (linmodel.outdir:
               a folder with other files is refused unless ``overwrite``; a rerun replaces its files);
               with ``paraview``, each snapshot also as .vtu files and the series as run.pvd
    psi0_perturbation  relative random change of Psi^0 (round-off ensembles; 0 = exact)
    direction_perturbation  random turn (radians) of each contact's line of centres, as disks placed
               off their sites would have it: a physically equivalent variant of the lattice
    force      run even where the memory estimate exceeds what the machine has (linmodel.memory)
    kernel     the fast stepper's candidate loop: 'numba' (compiled) or 'numpy' (the reference),
               same results; None: ``$LINMODEL_KERNEL``, else numba where it is installed
    threads    BLAS threads of this run (threadpoolctl; default 1: on a shared machine threads of
               one run fight each other and other runs for the cores); None: leave BLAS alone
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"scene must be a linmodel.Scene, got {type(scene).__name__}")
    theta_end, dtheta, snapshots = check_run(theta_end, dtheta, snapshots, method, solver, grading, dtheta_min,
                                             history_dtheta, psi0_perturbation, seed, direction_perturbation)
    if method == "graded":
        grading, dtheta_min = finite("grading", grading), finite("dtheta_min", dtheta_min)
    history_dtheta = float(history_dtheta)
    try:
        kernel = choose_kernel(kernel)
    except (ValueError, ImportError) as e:
        raise SceneError(str(e)) from None
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, numbers.Integral) or threads < 1):
        raise SceneError(f"threads must be an integer >= 1 or None, got {threads!r}")
    check_memory(scene, force=force)
    t_start = time.perf_counter()
    perturbation = (psi0_perturbation, seed, direction_perturbation)
    limits = contextlib.nullcontext() if threads is None else threadpool_limits(limits=int(threads))
    if out is None:
        with limits:
            return _simulate(scene, theta_end, dtheta, snapshots, method, solver, None, progress, history_dtheta,
                             skip_to_onset, stress, perturbation, grading, dtheta_min, t_start, paraview,
                             kernel, threads)
    outputs = ["history.csv", "summary.json"] + (["run.pvd"] if paraview else []) + [
        snapshot_name(s) for s in snapshots]
    with limits, OutputFolder(out, "linmodel run", overwrite=overwrite, outputs=outputs) as folder:
        return _simulate(scene, theta_end, dtheta, snapshots, method, solver, folder, progress, history_dtheta,
                         skip_to_onset, stress, perturbation, grading, dtheta_min, t_start, paraview,
                         kernel, threads)


def _simulate(scene, theta_end, dtheta, snapshots, method, solver, folder, progress, history_dtheta,
              skip_to_onset, stress, perturbation, grading, dtheta_min, t_start, vtk, kernel, threads):
    psi0_perturbation, seed, direction_perturbation = perturbation
    su = _setup(scene, method, solver, psi0_perturbation, seed, direction_perturbation)
    ops = su.ops

    written = []

    def write_snapshot(s, rows):
        _write_snapshot(folder, ops, s, su.Psi0, stress, vtk)
        written.append((s.theta, snapshot_name(s.theta)))
        infra.write_csv(folder.record("history.csv"), pd.DataFrame(rows))
        if vtk:
            infra.write_text(folder.record("run.pvd"), paraview.pvd_text(paraview.series_entries(written)))

    prog = Progress(theta_end, enabled=progress)
    first_row = first_slip_row(ops.lat, su.onset_contact) if math.isfinite(su.onset_exact) else None
    rec = Recorder(ops, su.Psi0, on_snapshot=write_snapshot if folder is not None else None, progress=prog,
                   first_row=first_row)
    ctx = StepContext(ops, su.lin if method != "cg" else LinearSolver(ops.K, "cg"), dtheta)
    stepper = plan = None
    if method == "graded":
        stepper_kind = "graded"
        n_grid = _run_graded(su, rec, ctx, theta_end, dtheta, snapshots, history_dtheta, grading, dtheta_min,
                             skip_to_onset)
    else:
        plan = _uniform_plan(theta_end, dtheta, snapshots, history_dtheta, su.onset_exact, skip_to_onset)
        stepper_kind = "fast" if method == "fast" and plan.hist_every >= FAST_MIN_STEPS_PER_SYNC else (
            "direct" if method == "fast" else method)
        _, stepper = _run_uniform(su, rec, ctx, plan, stepper_kind, kernel)
    prog.close()

    hist = rec.history()
    summary = _summary(scene, su, rec, ctx, hist, method, stepper_kind, dtheta,
                       theta_end if plan is None else plan.K * dtheta,
                       n_grid if plan is None else plan.K + 1, time.perf_counter() - t_start)
    summary.update(kernel=stepper.kernel if stepper is not None else None, threads=threads)
    if stepper is not None:
        summary.update(fast_syncs=stepper.n_syncs, fast_rollbacks=stepper.n_rollbacks,
                       fast_max_drift=stepper.max_drift, fast_response_columns=stepper.cache.n,
                       fast_candidates_max=stepper.candidates_max, fast_column_entries=stepper.column_entries,
                       fast_column_entries_broken_rows=stepper.column_entries_broken_rows)
    if method == "graded":
        summary.update(grading=grading, dtheta_min=dtheta_min)
    if psi0_perturbation or direction_perturbation:
        summary.update(psi0_perturbation=psi0_perturbation, direction_perturbation=direction_perturbation, seed=seed)
    summary["warnings"] = validity_warnings(su, hist)
    res = Result(scene=scene, ops=ops, Psi0=su.Psi0, onset_theta=summary["onset_theta"],
                 onset_theta_exact=su.onset_exact, summary=summary, history=hist, snapshots=rec.snapshots)
    if folder is not None:
        infra.write_csv(folder.record("history.csv"), hist)
        infra.write_json(folder.record("summary.json"), summary)  # last: it names the snapshots on disk
    return res


def _summary(scene, su, rec, ctx, hist, method, stepper_kind, dtheta, theta_end, steps, seconds) -> dict:
    lat = su.ops.lat
    ci, cj = lat.contact_ij()
    c_on = su.onset_contact
    return dict(
        scene=scene.to_dict(), method=method, stepper=stepper_kind if method != "graded" else "graded",
        solver=ctx.solver.method, dtheta=dtheta, theta_end=theta_end,
        onset_theta=None if rec.onset_theta is None else round(rec.onset_theta, 12),
        onset_theta_robust=None if rec.robust_onset is None else round(rec.robust_onset, 12),
        onset_robust_rule=(None if rec.first_row is None else
                           f"{rec.robust_k} of the {int(rec.first_row.sum())} contacts of the first slip's row"),
        onset_theta_exact=su.onset_exact if math.isfinite(su.onset_exact) else None,
        onset_contact=dict(i=int(ci[c_on]), j=int(cj[c_on]), dir="eta" if lat.is_eta[c_on] else "xi",
                           depth=int(lat.L - 1 - ci[c_on] - cj[c_on])),
        n_slipping_last_step=int(rec.last_broken),
        n_slipped_total=int(rec.slipped_ever.sum()),
        n_prescribed=int(su.ops.prescribed.sum()),
        n_tension_end=int(hist["n_tension"].iloc[-1]) if len(hist) else 0,
        total_slip_end=float(hist["total_slip"].iloc[-1]) if len(hist) else 0.0,
        steps=steps, steps_computed=rec.steps,
        solves=su.lin.n_solves + (ctx.solver.n_solves if ctx.solver is not su.lin else 0),
        max_equilibrium_residual=max(su.lin.max_residual, ctx.solver.max_residual),
        max_coulomb_violation=rec.coulomb,
        wall_seconds=seconds,
        environment=environment(),
        snapshots=sorted(rec.snapshots),
    )


def validity_warnings(su: _Setup, hist) -> list:
    """Where the scene leaves the linear model's validity at once (said in the summary)."""
    out = []
    n0 = int((su.N0 > 0).sum())
    if n0:
        out.append(f"{n0} contacts are in tension at theta = 0: the scene starts outside the model's validity "
                   "(the linear model keeps contacts a real packing would lose)")
    if math.isfinite(su.onset_exact) and su.onset_exact == 0.0:
        out.append("contacts break at theta = 0: the initial state is already at the Coulomb limit")
    if not math.isfinite(su.onset_exact):
        out.append("no contact ever slips under this wall rotation (no onset)")
    return out
