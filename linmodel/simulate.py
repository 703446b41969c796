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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from . import io, paraview
from .coulomb import onset_per_contact
from .equilibrium import initial_state, linear_response
from .graded import check_grading, graded_grid
from .memory import check_memory
from .observables import contact_table, site_table
from .outdir import OutputFolder
from .operators import build_operators
from .progress import Progress
from .provenance import environment
from .record import Recorder, Snapshot
from .scene import Scene, SceneError, _finite
from .solver import LinearSolver, SolverError
from .steploop import choose_kernel
from .stepping import FastStepper, StepContext, step_at

METHODS = ("fast", "direct", "cg", "graded")
SOLVERS = ("splu", "cholmod")
# the fast stepper pays for itself over many steps per sync. bench_ladder.csv: at 12 steps per
# sync (dtheta 4e-3) it wins at L = 30 and 100; at 6 (8e-3) it wins at L = 30 (0.40 s against
# 0.83 s) and loses at L = 100 (7.0 s against 5.1 s); at 5 and fewer the direct loop runs
FAST_MIN_STEPS_PER_SYNC = 6

__all__ = ["simulate", "load_run", "Result", "Snapshot", "check_run", "METHODS", "SOLVERS"]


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
        # the uniform grid maps a snapshot to its nearest step (one past theta_end's last step maps
        # to that step); the graded grid lands on it exactly
        dtheta = self.summary["dtheta"]
        graded = self.summary.get("method") == "graded"
        grid_tol = 0.0 if graded else 0.5 * dtheta
        if not graded and key == max(self.snapshots) and key < theta < key + dtheta:
            grid_tol = dtheta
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


def _snapshot_list(snapshots):
    if isinstance(snapshots, (str, bytes)) or not hasattr(snapshots, "__iter__"):
        raise SceneError(f"snapshots must be a list of numbers, got {snapshots!r}")
    return sorted(_finite("snapshots", s) for s in snapshots)


def check_run(theta_end, dtheta, snapshots, method, solver, grading=0.05, dtheta_min=1e-4,
              history_dtheta=0.05, psi0_perturbation=0.0, seed=0):
    """The run parameters as numbers ``(theta_end, dtheta, snapshots)``, or a SceneError naming
    the one out of its range. The CLI and ``simulate`` check the same way, before any work."""
    theta_end, dtheta = _finite("theta_end", theta_end), _finite("dtheta", dtheta)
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
    if _finite("history_dtheta", history_dtheta) <= 0:
        raise SceneError(f"history_dtheta must be > 0, got {history_dtheta}")
    if _finite("psi0_perturbation", psi0_perturbation) < 0:
        raise SceneError(f"psi0_perturbation must be >= 0, got {psi0_perturbation}")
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


def _setup(scene, method, solver, psi0_perturbation, seed) -> _Setup:
    ops = build_operators(scene)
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
    """One solve and eq. 14's update per point ``(theta, history row?, snapshot?)``."""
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


def simulate(scene: Scene, theta_end: float = 20.0, dtheta: float = 1e-4, snapshots=(),
             method: str = "fast", solver: str = "splu", out=None, progress: bool | None = False,
             history_dtheta: float = 0.05, skip_to_onset: bool = True, stress: bool = True,
             psi0_perturbation: float = 0.0, seed: int = 0, grading: float = 0.05,
             dtheta_min: float = 1e-4, overwrite: bool = False, force: bool = False,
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
    force      run even where the memory estimate exceeds what the machine has (linmodel.memory)
    kernel     the fast stepper's candidate loop: 'numba' (compiled) or 'numpy' (the reference),
               same results; None: ``$LINMODEL_KERNEL``, else numba where it is installed
    threads    BLAS threads of this run (threadpoolctl; default 1: on a shared machine threads of
               one run fight each other and other runs for the cores); None: leave BLAS alone
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"scene must be a linmodel.Scene, got {type(scene).__name__}")
    theta_end, dtheta, snapshots = check_run(theta_end, dtheta, snapshots, method, solver, grading, dtheta_min,
                                             history_dtheta, psi0_perturbation, seed)
    if method == "graded":
        grading, dtheta_min = _finite("grading", grading), _finite("dtheta_min", dtheta_min)
    history_dtheta = float(history_dtheta)
    try:
        kernel = choose_kernel(kernel)
    except (ValueError, ImportError) as e:
        raise SceneError(str(e)) from None
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, numbers.Integral) or threads < 1):
        raise SceneError(f"threads must be an integer >= 1 or None, got {threads!r}")
    check_memory(scene, force=force)
    t_start = time.perf_counter()
    limits = contextlib.nullcontext() if threads is None else threadpool_limits(limits=int(threads))
    with limits, (contextlib.nullcontext() if out is None else
                  OutputFolder(out, "linmodel run", overwrite=overwrite)) as folder:
        res = _simulate(scene, theta_end, dtheta, snapshots, method, solver, folder, progress, history_dtheta,
                        skip_to_onset, stress, psi0_perturbation, seed, grading, dtheta_min, t_start, paraview,
                        kernel, threads)
    return res


def _simulate(scene, theta_end, dtheta, snapshots, method, solver, folder, progress, history_dtheta,
              skip_to_onset, stress, psi0_perturbation, seed, grading, dtheta_min, t_start, vtk, kernel, threads):
    su = _setup(scene, method, solver, psi0_perturbation, seed)
    ops = su.ops

    written = []

    def write_snapshot(s, rows):
        _write_snapshot(folder, ops, s, su.Psi0, stress, vtk)
        written.append((s.theta, snapshot_name(s.theta)))
        io.write_csv(folder.record("history.csv"), pd.DataFrame(rows))
        if vtk:
            io.write_text(folder.record("run.pvd"), paraview.pvd_text(paraview.series_entries(written)))

    prog = Progress(theta_end, enabled=progress)
    rec = Recorder(ops, su.Psi0, on_snapshot=write_snapshot if folder is not None else None, progress=prog)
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
                       fast_candidates_max=stepper.candidates_max)
    if method == "graded":
        summary.update(grading=grading, dtheta_min=dtheta_min)
    if psi0_perturbation:
        summary.update(psi0_perturbation=psi0_perturbation, seed=seed)
    summary["warnings"] = validity_warnings(su, hist)
    res = Result(scene=scene, ops=ops, Psi0=su.Psi0, onset_theta=summary["onset_theta"],
                 onset_theta_exact=su.onset_exact, summary=summary, history=hist, snapshots=rec.snapshots)
    if folder is not None:
        io.write_csv(folder.record("history.csv"), hist)
        io.write_json(folder.record("summary.json"), summary)  # last: it names the snapshots on disk
    return res


def _summary(scene, su, rec, ctx, hist, method, stepper_kind, dtheta, theta_end, steps, seconds) -> dict:
    lat = su.ops.lat
    ci, cj = lat.contact_ij()
    c_on = su.onset_contact
    return dict(
        scene=scene.to_dict(), method=method, stepper=stepper_kind if method != "graded" else "graded",
        solver=ctx.solver.method, dtheta=dtheta, theta_end=theta_end,
        onset_theta=None if rec.onset_theta is None else round(rec.onset_theta, 12),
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


def snapshot_name(theta: float) -> str:
    """``theta_5.0000``: four decimals, more where needed to keep distinct snapshots apart."""
    for d in range(4, 13):
        if abs(round(theta, d) - theta) <= 1e-12 * max(1.0, abs(theta)):
            return f"theta_{theta:.{d}f}"
    return f"theta_{theta:.12f}"


def _write_snapshot(folder: OutputFolder, ops, s: Snapshot, Psi0, stress: bool, vtk: bool = False):
    contacts = contact_table(ops, s.N, s.T, s.Psi, Psi0, s.slipped)
    sites = site_table(ops, s.q, s.N, s.T, s.theta, stress=stress)
    with folder.folder(snapshot_name(s.theta)) as d:  # the snapshot appears whole or not at all
        io.write_csv(d / "contacts.csv", contacts)
        io.write_csv(d / "sites.csv", sites)
        io.write_npz(d / "state.npz", theta=s.theta, q=s.q, N=s.N, T=s.T, Psi=s.Psi, Psi0=Psi0, slipped=s.slipped,
                     Psi_eq=s.Psi_eq)
        if vtk:
            paraview.write_snapshot(d, paraview.model_meshes(ops, s.q, s.N, s.T, s.Psi, Psi0, s.slipped))


def load_run(path) -> Result:
    """A finished run's folder (``simulate(out=...)`` or ``linmodel run``) as a ``Result``, its
    snapshots read from their ``state.npz``; SceneError if the folder holds no finished run."""
    import json

    path = Path(path)
    try:
        summary = json.loads((path / "summary.json").read_text())
        hist = pd.read_csv(path / "history.csv")
    except (OSError, ValueError) as e:
        raise SceneError(f"{path} holds no finished run ({e})") from None
    scene = Scene(**summary["scene"])
    ops = build_operators(scene)
    snaps, Psi0 = {}, None
    for theta in summary["snapshots"]:
        with np.load(path / snapshot_name(theta) / "state.npz") as z:
            Psi0 = z["Psi0"]
            snaps[float(theta)] = Snapshot(theta=float(z["theta"]), q=z["q"], N=z["N"], T=z["T"], Psi=z["Psi"],
                                           slipped=z["slipped"], Psi_eq=z["Psi_eq"] if "Psi_eq" in z else z["Psi"])
    if Psi0 is None:
        from .equilibrium import initial_state

        Psi0 = initial_state(ops).Psi0
    onset_exact = summary["onset_theta_exact"] if summary["onset_theta_exact"] is not None else math.inf
    return Result(scene=scene, ops=ops, Psi0=Psi0, onset_theta=summary["onset_theta"], onset_theta_exact=onset_exact,
                  summary=summary, history=hist, snapshots=snaps)
