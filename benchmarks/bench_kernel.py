"""The fast stepper's compiled kernel against its NumPy path, the direct loop and the code before
the kernel (issue 24). Every run is its own process (peak memory is its own), one at a time;
the variants of a scene are timed side by side, repeat after repeat.

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_kernel.py --parts scenes,big,micro

Parts:
scenes  the paper scene (L = 100, mu = 0.5) and Fig. 4's (L = 100, mu = 0.1), theta 0-20,
        dtheta 1e-4: kernel 'numba' and 'numpy' over the whole range (median of --repeats; the
        NumPy path once on the scenes of --numpy-once, where one run takes most of an hour); the
        direct loop over a window past the onset, its time per step extrapolated to the steps
        the fast runs computed; the fast stepper before the kernel (git commit --base, taken
        with git archive) once. Kernel against NumPy path at theta = 20: the largest difference
        of Psi, N and T relative to their largest value, and whether the onset (angle and
        contacts), the contacts broken in the last step and those ever slipped are identical.
big     L = 300, mu = 0.5: the kernel's time and peak memory (median of --repeats), and one
        NumPy-path run for the same comparison.
micro   (bench_kernel_micro.csv) the kernel's column update on the block layouts it could use,
        at the scenes' sizes; a solve against adding columns (FastStepper.RESOLVE_COST); the
        residual check against a solve (linmodel.solver).
roofline (bench_kernel_roofline.csv) what bounds Fig. 4's kernel: one run of Fig. 4's scene
        counting the response-column entries its candidate loop adds (and the part on rows of
        candidates that broke in their interval: what freezing the other rows could save at
        most), against the machine's ceiling for such adds, timed side by side at Fig. 4's late
        size: the kernel's add, BLAS's dgemv on the same columns (its sums reordered, so not
        exact: a ceiling, not an option) and one read of every entry; the floor of the run's
        column adds at each of those rates.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_model import PAPER, write_csv  # the scene and the CSV header every benchmark writes

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def worker(cfg: dict) -> dict:
    """One run: time, peak memory, summary and the state at theta_end (saved to cfg['save'])."""
    import resource

    # here, not at the top: the worker's PYTHONPATH picks the linmodel (this checkout or --base)
    from linmodel import Scene, simulate

    kw = dict(theta_end=cfg["theta_end"], dtheta=1e-4, snapshots=[cfg["theta_end"]], method=cfg["method"],
              stress=False)
    if "kernel" in cfg:
        kw["kernel"] = cfg["kernel"]
    if "solver" in cfg:
        kw["solver"] = cfg["solver"]
    t = time.perf_counter()
    r = simulate(Scene(**cfg["scene"]), **kw)
    sec = time.perf_counter() - t
    s = r.state(cfg["theta_end"])
    np.savez(cfg["save"], Psi=s.Psi, N=s.N, T=s.T, slipped=s.slipped, ever=s.Psi != r.Psi0)
    keep = ("stepper", "kernel", "solver", "solves", "steps_computed", "onset_theta", "onset_contact", "n_slipped_total",
            "fast_rollbacks", "fast_syncs", "fast_response_columns", "fast_candidates_max", "fast_column_entries",
            "fast_column_entries_broken_rows")
    return dict(seconds=sec, peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                summary={k: r.summary.get(k) for k in keep})


def run(cfg: dict, pythonpath: str) -> dict:
    env = dict(os.environ, PYTHONPATH=pythonpath, OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    p = subprocess.run([sys.executable, __file__, "--worker", json.dumps(cfg)], capture_output=True, text=True,
                       env=env, cwd=ROOT)
    if p.returncode != 0:
        raise RuntimeError(f"worker failed: {cfg}\n{p.stderr[-2000:]}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    print(f"  {cfg['label']}: {out['seconds']:.1f} s", flush=True)
    return out


def compare(a: str, b: str) -> dict:
    """Kernel run ``a`` against NumPy-path run ``b`` at theta_end."""
    x, y = np.load(a), np.load(b)
    rel = {f"max_rel_diff_{f}": float(np.abs(x[f] - y[f]).max() / max(np.abs(y[f]).max(), 1e-300))
           for f in ("Psi", "N", "T")}
    return dict(**rel, slipped_last_step_identical=bool(np.array_equal(x["slipped"], y["slipped"])),
                ever_slipped_identical=bool(np.array_equal(x["ever"], y["ever"])))


def load_average() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def part_scenes(tmp: Path, repeats: int, base_path: str, scenes, window: float, big: bool, numpy_once=(),
                theta_end: float = 20.0, only=None, solvers=("splu",)):
    rows = []
    here = str(ROOT)
    for name, scene in scenes:
        full = dict(scene=scene, theta_end=theta_end, method="fast")
        variants = [("numba", dict(full, kernel="numba"), here), ("numpy", dict(full, kernel="numpy"), here)]
        # another solver's kernel run (and NumPy path, once): the same scheme with other factors
        for sv in solvers[1:]:
            variants += [(f"numba+{sv}", dict(full, kernel="numba", solver=sv), here),
                         (f"numpy+{sv}", dict(full, kernel="numpy", solver=sv), here)]
        if not big:
            variants.append(("direct", dict(scene=scene, theta_end=None, method="direct"), here))
        variants = [v for v in variants if only is None or v[0].split("+")[0] in only]
        results = {v[0]: [] for v in variants}
        for rep in range(repeats):
            for label, cfg, path in variants:
                if label.startswith("numpy") and rep > 0 and name in numpy_once:
                    continue  # one NumPy-path run (it takes most of an hour here) gives the comparison
                cfg = dict(cfg, label=f"{name} {label} #{rep + 1}", save=str(tmp / f"{name}_{label}_{rep}.npz"))
                if label == "direct":
                    onset = results["numba"][0]["summary"]["onset_theta"]
                    cfg["theta_end"] = round(onset + window, 4)
                results[label].append(dict(run(cfg, path), theta_end=cfg["theta_end"]))
        if base_path and not big and (only is None or "base" in only):
            cfg = dict(full, label=f"{name} before the kernel", save=str(tmp / f"{name}_base.npz"))
            results["base"] = [run(cfg, base_path)]
        fast_steps = results["numba"][0]["summary"]["steps_computed"]
        med = {k: float(np.median([r["seconds"] for r in v])) for k, v in results.items()}
        for label, rs in results.items():
            s = rs[0]["summary"]
            secs = [r["seconds"] for r in rs]
            row = dict(scene=name, L=scene["L"], mu=scene["mu"], variant=label, kernel=s.get("kernel"),
                       solver=s.get("solver"),
                       theta_range=f"0-{theta_end:g}" if label != "direct" else f"{s['onset_theta']}..{rs[0]['theta_end']}",
                       repeats=len(rs), seconds=";".join(f"{t:.2f}" for t in secs), seconds_median=med[label],
                       steps_computed=s["steps_computed"], us_per_step=1e6 * med[label] / s["steps_computed"],
                       peak_mb_max=max(r["peak_mb"] for r in rs), solves=s["solves"],
                       n_slipped_total=s["n_slipped_total"], onset_theta=s["onset_theta"],
                       fast_rollbacks=s.get("fast_rollbacks"), fast_response_columns=s.get("fast_response_columns"),
                       fast_candidates_max=s.get("fast_candidates_max"))
            if label == "direct":
                row["seconds_extrapolated"] = med[label] / s["steps_computed"] * fast_steps
            rows.append(row)
        t_direct = next((r["seconds_extrapolated"] for r in rows if r["scene"] == name and r["variant"] == "direct"),
                        None)
        for row in rows:
            if row["scene"] != name:
                continue
            t = row.get("seconds_extrapolated", row["seconds_median"])
            row["speedup_of_numba"] = t / med["numba"]
            if t_direct:
                row["vs_direct"] = t_direct / t
        for sv in solvers:  # each solver's kernel against its own NumPy path (and another solver's against splu's)
            k, n = ("numba", "numpy") if sv == "splu" else (f"numba+{sv}", f"numpy+{sv}")
            if k not in results:
                continue
            same = identity(tmp, name, results, k, n) if n in results else {}
            if sv == "splu":
                for rep in range(1, len(results[k])):  # the kernel's own repeats: the same bits
                    same[f"numba_repeat_{rep + 1}_identical"] = compare(tmp / f"{name}_numba_{rep}.npz",
                                                                        tmp / f"{name}_numba_0.npz")["max_rel_diff_Psi"] == 0
            elif "numba" in results:  # other factors round differently: how far that moves the state
                same.update({f"splu_{f}": v for f, v in identity(tmp, name, results, k, "numba").items()})
            for row in rows:
                if row["scene"] == name and row["variant"] == k:
                    row.update(same)
        print(rows[-len(results):], flush=True)
    return rows


def identity(tmp: Path, name: str, results: dict, a: str, b: str) -> dict:
    """Run ``a``'s first repeat against ``b``'s at theta_end: state differences, same onset and sets."""
    x, y = results[a][0]["summary"], results[b][0]["summary"]
    same = compare(tmp / f"{name}_{a}_0.npz", tmp / f"{name}_{b}_0.npz")
    same.update(onset_identical=(x["onset_theta"], x["onset_contact"]) == (y["onset_theta"], y["onset_contact"]),
                n_slipped_identical=x["n_slipped_total"] == y["n_slipped_total"],
                rollbacks_identical=x["fast_rollbacks"] == y["fast_rollbacks"])
    return same


def timed(f, n=7):
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def part_micro():
    """Layouts of the kernel's update, a solve against adding columns, the residual's cost."""
    # in the micro worker: numba (heavy, optional) and this checkout's linmodel (its PYTHONPATH)
    from numba import njit

    from linmodel import Scene, kernel
    from linmodel.operators import build_operators
    from linmodel.solver import LinearSolver
    from linmodel.steploop import add_columns
    from linmodel.stepping import FastStepper, ResponseCache, StepContext

    @njit
    def one_column_per_pass(FC, MHt, cols, d, n):  # rows of a C-ordered block, one column at a time
        for a in range(n):
            c, da = MHt[cols[a]], d[a]
            for r in range(FC.size):
                FC[r] += c[r] * da

    @njit
    def fortran_block(FC, MH, cols, d, n):  # MH[r, j] of a Fortran-ordered block
        for a in range(n):
            j, da = cols[a], d[a]
            for r in range(FC.size):
                FC[r] += MH[r, j] * da

    @njit
    def c_block_rows(FC, MH, cols, d, n):  # MH[r, j] of a C-ordered block (rows contiguous)
        for r in range(FC.size):
            acc = FC[r]
            for a in range(n):
                acc += MH[r, cols[a]] * d[a]
            FC[r] = acc

    rows = []
    rng = np.random.default_rng(0)
    for nC, nS, what in ((300, 160, "paper scene late (L = 100, mu = 0.5)"), (2200, 1300, "Fig. 4 late (mu = 0.1)")):
        MHt = rng.standard_normal((nS + 64, 2 * nC))
        cols = np.sort(rng.choice(nS + 64, nS, replace=False))
        d = rng.standard_normal(nS) * 1e-6
        MH_F, MH_C = np.asfortranarray(MHt.T), np.ascontiguousarray(MHt.T)
        for name, f, M in (("C rows, four columns per pass (kernel.add_columns)", kernel.add_columns, MHt),
                           ("C rows, one column per pass", one_column_per_pass, MHt),
                           ("Fortran block MH[r, j]", fortran_block, MH_F),
                           ("C block MH[r, j], running sum per row", c_block_rows, MH_C)):
            FC = rng.standard_normal(2 * nC)
            f(FC, M, cols, d, nS)
            t = timed(lambda: f(FC, M, cols, d, nS), n=max(5, int(3e7 / (nC * nS))))
            rows.append(dict(part="layout", case=what, variant=name, candidates=nC, broken=nS, us_per_step=1e6 * t,
                             gmac_per_s=2 * nC * nS / t / 1e9, gb_per_s=16 * nC * nS / t / 1e9))
            print(rows[-1], flush=True)
        FC = rng.standard_normal(2 * nC)
        t = timed(lambda: add_columns(FC, MHt, cols, d), n=5)
        rows.append(dict(part="layout", case=what, variant="NumPy path (steploop.add_columns)", candidates=nC,
                         broken=nS, us_per_step=1e6 * t, gmac_per_s=2 * nC * nS / t / 1e9, gb_per_s=16 * nC * nS / t / 1e9))
    for L in (30, 100, 300):
        ops = build_operators(Scene(**dict(PAPER, L=L)))
        lin = LinearSolver(ops.K)
        ctx = StepContext(ops, lin, 1e-4)
        cache = ResponseCache(ctx)
        cs = rng.choice(ctx.nc, 128, replace=False)
        cache.ensure(cs)
        Psi = rng.standard_normal(ctx.nc)
        t_state = timed(lambda: ctx.solve_state(1.0, Psi))
        b = ops.rhs(1.0, Psi)
        t_solve = timed(lambda: lin._direct(b))
        t_res = timed(lambda: lin._residual(lin._direct(b), b)) - t_solve
        p, w = cache.pos[cs], rng.standard_normal(cs.size)
        t_add = timed(lambda: cache.matvec(p, w, kernel.add_columns_to))
        per_nnz = t_state / lin.factor_nnz
        per_entry = t_add / (cs.size * 2 * ctx.nc)
        rows.append(dict(part="resolve", case=f"L = {L}", variant="solve_state vs cache.matvec (compiled add)",
                         factor_nnz=lin.factor_nnz, column_length=2 * ctx.nc, solve_state_ms=1e3 * t_state,
                         solve_ms=1e3 * t_solve, matvec_128_columns_ms=1e3 * t_add,
                         cost_ratio_per_nnz_vs_entry=per_nnz / per_entry,
                         resolve_above=FastStepper.RESOLVE_COST * lin.factor_nnz / (2 * ctx.nc)))
        rows.append(dict(part="residual", case=f"L = {L}", variant="K @ x and two norms after a solve",
                         solve_ms=1e3 * t_solve, residual_ms=1e3 * t_res, residual_over_solve=t_res / t_solve))
        print(rows[-2:], flush=True)
    return rows


def part_roofline_micro(shapes=((2200, 1300), (1000, 440), (300, 160))):
    """Entries per second of three ways to add ``nS`` columns of length ``2 nC``, side by side."""
    from linmodel import kernel

    rng = np.random.default_rng(0)
    rows = []
    for nC, nS in shapes:
        MHt = rng.standard_normal((nS + 64, 2 * nC))
        cols = np.sort(rng.choice(nS + 64, nS, replace=False))
        MS = np.ascontiguousarray(MHt[cols])  # BLAS gets the columns contiguous: its best case
        d = rng.standard_normal(nS) * 1e-6
        FC = rng.standard_normal(2 * nC)

        def blas():
            FC[:] += d @ MS

        variants = (("kernel.add_columns (exact, the kernel's)", lambda: kernel.add_columns(FC, MHt, cols, d, nS)),
                    ("BLAS dgemv on the same columns (sums reordered: a ceiling)", blas),
                    ("one read of every entry (np.add.reduce)", lambda: MS.sum()))
        for _, f in variants:
            f()
        n = max(7, int(3e8 / (nC * nS)))
        ts = {name: [] for name, _ in variants}
        for _ in range(n):  # interleaved: the three see the same load
            for name, f in variants:
                t = time.perf_counter()
                f()
                ts[name].append(time.perf_counter() - t)
        for name, _ in variants:
            t = float(np.median(ts[name]))
            rows.append(dict(part="ceiling", variant=name, candidates=nC, broken=nS, repeats=n, us_per_step=1e6 * t,
                             entries_per_s=2 * nC * nS / t, gb_per_s=16 * nC * nS / t / 1e9))
        print(rows[-3:], flush=True)
    return rows


def part_roofline(tmp: Path, L: int, theta_end: float, mu: float = 0.1) -> list:
    r = run(dict(scene=dict(PAPER, L=L, mu=mu), theta_end=theta_end, method="fast", kernel="numba",
                 label=f"L = {L}, mu = {mu:g} numba, counting (theta 0-{theta_end:g})", save=str(tmp / "roofline.npz")),
            str(ROOT))
    s = r["summary"]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    p = subprocess.run([sys.executable, __file__, "--roofline-worker"], capture_output=True, text=True, env=env,
                       cwd=ROOT, check=True)
    ceil = json.loads(p.stdout.strip().splitlines()[-1])
    W, Wb = s["fast_column_entries"], s["fast_column_entries_broken_rows"]
    scene = "Fig. 4's scene" if (L, mu) == (100, 0.1) else f"L = {L}, mu = {mu:g}"
    rows = [dict(part="run", variant=f"{scene}, kernel numba", L=L, mu=mu, theta_range=f"0-{theta_end:g}",
                 seconds=r["seconds"], steps_computed=s["steps_computed"], column_entries=W,
                 column_entries_broken_rows=Wb, frozen_rows_gain_bound=W / Wb if Wb else None,
                 entries_per_s=W / r["seconds"], fast_candidates_max=s["fast_candidates_max"],
                 fast_response_columns=s["fast_response_columns"])]
    big = max(c["candidates"] for c in ceil)
    for c in ceil:
        rows.append(c)
        if c["candidates"] == big:
            rows.append(dict(part="floor", variant=c["variant"], candidates=c["candidates"], broken=c["broken"],
                             column_entries=W, seconds=W / c["entries_per_s"]))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker")
    ap.add_argument("--micro-worker", action="store_true")
    ap.add_argument("--roofline-worker", action="store_true")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--parts", default="scenes,big,micro")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--big-repeats", type=int, default=None, help="repeats of the big scene (default: --repeats)")
    ap.add_argument("--theta-end", type=float, default=20.0, help="the fast runs' last theta (the scenes part)")
    ap.add_argument("--only", default=None, help="variants to run, of numba,numpy,direct,base (default: all)")
    ap.add_argument("--name", default="bench_kernel", help="CSV name in --out (a part run on its own keeps the others')")
    ap.add_argument("--base", default="9b9b941", help="git commit of the fast stepper before the kernel ('' to skip)")
    ap.add_argument("--direct-window", type=float, default=0.3, help="theta past the onset the direct loop runs")
    ap.add_argument("--scenes", default="paper,fig4")
    ap.add_argument("--L", type=int, default=100, help="L of the two paper scenes")
    ap.add_argument("--big-L", type=int, default=300)
    ap.add_argument("--roofline-L", type=int, default=None, help="L of the roofline's run (default: --L)")
    ap.add_argument("--roofline-mu", type=float, default=0.1, help="mu of the roofline's run (default: Fig. 4's)")
    ap.add_argument("--roofline-name", default="bench_kernel_roofline", help="CSV name of the roofline part")
    ap.add_argument("--solvers", default="splu", help="solvers of the kernel runs, the default first (e.g. "
                                                      "splu,cholmod: the kernel and NumPy path with CHOLMOD beside them)")
    ap.add_argument("--numpy-once", default="fig4", help="scenes whose NumPy path runs once, not --repeats times "
                                                         "(the L = 300 scene's always does)")
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(worker(json.loads(a.worker)), default=float))
        return
    if a.micro_worker:
        print(json.dumps(part_micro(), default=float))
        return
    if a.roofline_worker:
        print(json.dumps(part_roofline_micro(), default=float))
        return
    cmd = "OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_kernel.py " + " ".join(sys.argv[1:])
    out = Path(a.out)
    parts = a.parts.split(",")
    only = None if a.only is None else a.only.split(",")
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        base = ""
        if a.base:
            (tmp / "base").mkdir()
            arch = subprocess.run(["git", "-C", str(ROOT), "archive", a.base, "linmodel"], capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", str(tmp / "base")], input=arch.stdout, check=True)
            base = str(tmp / "base")
        run(dict(scene=dict(PAPER, L=10), theta_end=3.0, method="fast", kernel="numba", label="warm-up (numba's cache)",
                 save=str(tmp / "warm.npz")), str(ROOT))
        load0 = load_average()
        rows = []
        names = a.scenes.split(",")
        scenes = [(n, s) for n, s in (("paper", dict(PAPER, L=a.L)), ("fig4", dict(PAPER, L=a.L, mu=0.1)))
                  if n in names]
        def note():
            return (f"   (load average at start {load0}, now {load_average()}; direct loop over theta onset..onset+"
                    f"{a.direct_window}, seconds_extrapolated = its time per step x the fast runs' steps; 'base' is "
                    f"the fast stepper of commit {a.base} before the kernel, one run; speedup_of_numba = this "
                    "variant's time over the kernel's)")

        # written after every scene: an interrupted benchmark keeps the scenes it finished
        for scene in scenes if "scenes" in parts else []:
            rows += part_scenes(tmp, a.repeats, base, [scene], a.direct_window, big=False,
                                numpy_once=a.numpy_once.split(","), theta_end=a.theta_end, only=only,
                                solvers=a.solvers.split(","))
            write_csv(out / f"{a.name}.csv", rows, cmd + note())
        if "big" in parts:
            rows += part_scenes(tmp, a.big_repeats or a.repeats, "", [(f"L{a.big_L}", dict(PAPER, L=a.big_L))],
                                a.direct_window, big=True, numpy_once=[f"L{a.big_L}"], only=only,
                                solvers=a.solvers.split(","))
            write_csv(out / f"{a.name}.csv", rows, cmd + note())
        if "roofline" in parts:
            write_csv(out / f"{a.roofline_name}.csv", part_roofline(tmp, a.roofline_L or a.L, a.theta_end, a.roofline_mu),
                      cmd + f"   (load average at start {load0}, now {load_average()}; floor = the run's column "
                      "entries at that variant's rate at the largest size, the run's last interval's)")
        if "micro" in parts:  # in a process of its own too: this checkout's linmodel, not an installed one
            env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
            p = subprocess.run([sys.executable, __file__, "--micro-worker"], capture_output=True, text=True, env=env,
                               cwd=ROOT, check=True)
            write_csv(out / "bench_kernel_micro.csv", json.loads(p.stdout.strip().splitlines()[-1]),
                      cmd + f"   (load average {load_average()})")


if __name__ == "__main__":
    main()
