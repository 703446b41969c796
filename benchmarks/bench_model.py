"""Run time against error of the model's methods (issue 5). `make bench` runs it.

Every configuration runs in its own subprocess (so peak memory is its own), one at a time.
Parts (``--parts``):

speed   the paper scene (L = 100, theta 0..20, dtheta = 1e-4): direct (one solve per step),
        fast (certified incremental), fast with CHOLMOD when installed, and the paper's CG
        (run over a theta window past the onset and extrapolated per step); fields compared
        with the direct loop.
ladder  L = 30 and L = 100, fast method on a dtheta ladder against a fine reference, with an
        ensemble of reference runs perturbed at round-off (Psi0 * (1 + 1e-12 xi)) for the
        spread of the late measures.
stress  numerical stability over the parameter ranges of the issue (every run returns within
        the residual / Coulomb tolerances or stops with a named limit).
big     L = 300 (45,150 particles), paper loop to theta = 20: wall time and peak memory; and
        Fig. 4's scene (L = 100, mu = 0.1), where most of the time over 1,000 contacts slide.
memory  the finding behind the graded loop: at L = 30, coarse steps (4e-3) up to theta_s and fine
        ones (1.25e-4) after it, or the reverse, and the slip field error at theta = 5.
adaptive dtheta driven by the Coulomb overshoot (tried, not kept), against uniform steps.
solvers factorization and solve time of the reduced stiffness for each solver and ordering
        (SuperLU orderings, CHOLMOD simplicial/supernodal when scikit-sparse is installed) at
        L = 30, 100, 300: medians of repeated solves, one and 64 right-hand sides.

Results: ``<out>/bench_<part>.csv`` (with the command, date and machine in a comment header)
and ``<out>/error_vs_time.png``.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


# ---------------------------------------------------------------------------- worker
def worker(cfg: dict) -> dict:
    import resource

    from linmodel import Scene, simulate
    from linmodel.scene import SceneError
    from linmodel.solver import SolverError

    sc = Scene(**cfg["scene"])
    snaps = cfg.get("snapshots", [])
    t = time.perf_counter()
    try:
        r = simulate(sc, theta_end=cfg["theta_end"], dtheta=cfg["dtheta"], snapshots=snaps,
                     method=cfg.get("method", "fast"), solver=cfg.get("solver", "splu"),
                     psi0_perturbation=cfg.get("perturb", 0.0), seed=cfg.get("seed", 0),
                     stress=False, **cfg.get("extra", {}))
    except (SceneError, SolverError, MemoryError) as e:
        return dict(error=f"{type(e).__name__}: {e}", seconds=time.perf_counter() - t,
                    peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    sec = time.perf_counter() - t
    out = dict(seconds=sec, peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               summary={k: v for k, v in r.summary.items() if k != "scene"})
    if cfg.get("save"):
        e = r.ops.lat.is_eta
        arrs = {f"slip_{th:g}": (r.state(th).Psi - r.Psi0)[e] for th in snaps}
        h = r.history
        np.savez(cfg["save"], theta=h["theta"].to_numpy(), torque=h["wall_torque"].to_numpy(),
                 total_slip=h["total_slip"].to_numpy(), **arrs)
    return out


def run_cfg(cfg: dict, reuse: bool = False) -> dict:
    """Run one configuration in a fresh process. With ``reuse``, a saved run of the very same
    configuration (its arrays and a JSON sidecar holding this cfg) is returned instead."""
    side = Path(cfg["save"]).with_suffix(".json") if cfg.get("save") else None
    if reuse and side is not None and side.exists() and Path(cfg["save"]).exists():
        rec = json.loads(side.read_text())
        if rec.get("cfg") == cfg:
            return {**rec["result"], "reused": True}
    r = _run_cfg(cfg)
    if side is not None and "error" not in r:
        side.write_text(json.dumps(dict(cfg=cfg, result=r), default=float))
    return r


def _run_cfg(cfg: dict) -> dict:
    p = subprocess.run([sys.executable, __file__, "--worker", json.dumps(cfg)], capture_output=True, text=True)
    if p.returncode != 0:
        return dict(error=p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}")
    return json.loads(p.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------- helpers
PAPER = dict(L=100, mu=0.5, kt=0.1, alpha0=60.0, phig=-15.0)


def header(cmd: str) -> str:
    return (f"# command: {cmd}\n# date: {datetime.datetime.now().isoformat(timespec='seconds')}\n"
            f"# machine: {platform.node()} {platform.machine()} {os.cpu_count()} cores, python {platform.python_version()}\n")


def write_csv(path: Path, rows: list, cmd: str):
    import pandas as pd

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fh.write(header(cmd))
        pd.DataFrame(rows).to_csv(fh, index=False, float_format="%.6g")
    print(f"wrote {path}", flush=True)


def load(path):
    return dict(np.load(path))


def rel(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def torque_at(d, th):
    return float(np.interp(th, d["theta"], d["torque"]))


def slip_total(d, th):
    return float(np.abs(d[f"slip_{th:g}"]).sum())


# ---------------------------------------------------------------------------- parts
def part_speed(out: Path, cmd: str, repeats: int, tmp: Path):
    rows = []
    snaps = [5.0, 10.0, 20.0]
    base = dict(scene=PAPER, theta_end=20.0, dtheta=1e-4, snapshots=snaps)
    ref_path = tmp / "speed_direct.npz"
    r = run_cfg({**base, "method": "direct", "save": str(ref_path)})
    rows.append(dict(method="direct (splu, one solve per step)", repeats=1, **_flat(r)))
    ref = load(ref_path)
    from linmodel.solver import have_cholmod

    variants = [("fast (splu)", dict(method="fast"))]
    if have_cholmod():
        variants.append(("fast (cholmod)", dict(method="fast", solver="cholmod")))
    for name, extra in variants:
        ts = []
        for k in range(repeats):
            p = tmp / f"speed_{k}.npz"
            rr = run_cfg({**base, **extra, "save": str(p)})
            ts.append(rr)
        secs = [t["seconds"] for t in ts]
        d = load(tmp / "speed_0.npz")
        rr = ts[int(np.argsort(secs)[len(secs) // 2])]
        row = dict(method=name, repeats=repeats, **_flat(rr))
        row["seconds_median"] = float(np.median(secs))
        row["speedup_vs_direct"] = rows[0]["seconds"] / row["seconds_median"]
        row["slip_rel_l2_theta5"] = rel(d["slip_5"], ref["slip_5"])
        row["slip_rel_l2_theta10"] = rel(d["slip_10"], ref["slip_10"])
        row["slip_rel_l2_theta20"] = rel(d["slip_20"], ref["slip_20"])
        row["total_slip20_rel"] = slip_total(d, 20.0) / slip_total(ref, 20.0) - 1
        row["torque20_rel"] = torque_at(d, 20.0) / torque_at(ref, 20.0) - 1
        rows.append(row)
    # the paper's CG: a window past the onset, extrapolated per step to the whole run
    onset = rows[0].get("onset_theta_exact") or 2.2
    win = 0.3
    rr = run_cfg(dict(scene=PAPER, theta_end=onset + win, dtheta=1e-4, method="cg", snapshots=[onset + win]))
    row = dict(method=f"cg rtol 1e-6 (paper; theta {onset:.2f}..{onset + win:.2f}, extrapolated)", repeats=1,
               **_flat(rr))
    if "steps_computed" in row:
        per = row["seconds"] / max(row["steps_computed"], 1)
        row["seconds_extrapolated_0_20"] = per * 200001
    rows.append(row)
    write_csv(out / "bench_speed.csv", rows, cmd)


def _flat(r):
    if "error" in r:
        return dict(error=r["error"])
    s = r["summary"]
    return dict(seconds=r["seconds"], peak_mb=r["peak_mb"], stepper=s.get("stepper"), solves=s["solves"], steps=s["steps"],
                steps_computed=s["steps_computed"], onset_theta=s["onset_theta"],
                onset_theta_exact=s["onset_theta_exact"], max_residual=s["max_equilibrium_residual"],
                max_coulomb_violation=s["max_coulomb_violation"], n_slipped_total=s["n_slipped_total"])


def part_ladder(out: Path, cmd: str, tmp: Path, sizes=(30, 100), ensemble=4, reuse=False):
    rows = []
    for L in sizes:
        sc = dict(PAPER, L=L)
        det = 5.0  # deterministic window: before the zones compete
        snaps = [det, 20.0]
        ref_dt = 1.25e-5 if L <= 30 else 2.5e-5
        refp = tmp / f"ladder_ref_L{L}.npz"
        r = run_cfg(dict(scene=sc, theta_end=20.0, dtheta=ref_dt, snapshots=snaps, save=str(refp)), reuse)
        ref = load(refp)
        rows.append(dict(L=L, method="fast", dtheta=ref_dt, role="reference", reused=r.get("reused", False), **_flat(r)))
        # round-off ensemble of the reference: the spread of the late measures
        ens = []
        for s in range(ensemble):
            p = tmp / f"ladder_ens_L{L}_{s}.npz"
            run_cfg(dict(scene=sc, theta_end=20.0, dtheta=ref_dt, snapshots=snaps, save=str(p), perturb=1e-12, seed=s), reuse)
            ens.append(load(p))
        # the late measures are chaotic: the ensemble (with the reference) gives their mean and spread
        slips = np.array([slip_total(e, 20.0) for e in ens + [ref]])
        torques = np.array([torque_at(e, 20.0) for e in ens + [ref]])
        mean_slip, mean_torque = float(slips.mean()), float(torques.mean())
        spread_slip = float(np.std(slips / mean_slip, ddof=1))
        spread_torque = float(np.std(torques / mean_torque, ddof=1))
        spread_field = float(np.median([rel(e["slip_20"], ref["slip_20"]) for e in ens]))
        # a second-order check that the reference has converged: its own error estimate
        half = tmp / f"ladder_ref2_L{L}.npz"
        r2 = run_cfg(dict(scene=sc, theta_end=20.0, dtheta=2 * ref_dt, snapshots=snaps, save=str(half)), reuse)
        ref_err = rel(load(half)[f"slip_{det:g}"], ref[f"slip_{det:g}"])  # ~ error of the reference (1st order)
        rows.append(dict(L=L, method="fast", dtheta=2 * ref_dt, role="reference check", reused=r2.get("reused", False), **_flat(r2),
                         field_err_det=ref_err))
        runs = [(method, dt, {}) for dt in (2e-2, 1e-2, 8e-3, 4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1e-4)
                for method in ("fast", "direct") if method == "fast" or dt >= (5e-4 if L <= 30 else 1e-3)]
        # the graded loop (linmodel.graded): coarse steps, refined toward theta = 5 and 20
        runs += [("graded", H, dict(grading=c, dtheta_min=1e-4)) for H in (0.1, 0.05, 0.02)
                 for c in (0.5, 0.1, 0.05, 0.02, 0.01)]
        runs += [("graded", H, dict(grading=c, dtheta_min=hm)) for H in (1.0, 0.5, 0.2)
                 for c in (0.5, 0.2) for hm in (1e-4, 1e-3)]
        for method, dt, extra in runs:
            tag = "_".join(f"{k}{v:g}" for k, v in extra.items())
            p = tmp / f"ladder_L{L}_{method}_{dt:g}{tag}.npz"
            r = run_cfg(dict(scene=sc, theta_end=20.0, dtheta=dt, snapshots=snaps, save=str(p), method=method,
                             extra=extra))
            if "error" in r:
                rows.append(dict(L=L, method=method, dtheta=dt, role="ladder", **extra, **_flat(r)))
                continue
            repeats = 1
            if r["seconds"] < 5.0:  # cheap: the median of 3, since short runs are the noisiest
                more = [run_cfg(dict(scene=sc, theta_end=20.0, dtheta=dt, snapshots=snaps, method=method,
                                     extra=extra)) for _ in range(2)]
                r = {**r, "seconds": float(np.median([r["seconds"]] + [m["seconds"] for m in more]))}
                repeats = 3
            d = load(p)
            rows.append(dict(
                L=L, method=method, dtheta=dt, role="ladder", repeats=repeats, **extra, **_flat(r),
                onset_err=(r["summary"]["onset_theta"] - r["summary"]["onset_theta_exact"]),
                field_err_det=rel(d[f"slip_{det:g}"], ref[f"slip_{det:g}"]),
                total_slip20_err=abs(slip_total(d, 20.0) / slip_total(ref, 20.0) - 1),
                torque20_err=abs(torque_at(d, 20.0) / torque_at(ref, 20.0) - 1),
                total_slip20_dev=abs(slip_total(d, 20.0) / mean_slip - 1),
                torque20_dev=abs(torque_at(d, 20.0) / mean_torque - 1),
                field20_err=rel(d["slip_20"], ref["slip_20"]),
                ensemble_spread_total_slip=spread_slip, ensemble_spread_torque=spread_torque,
                ensemble_field20_diff=spread_field))
            write_csv(out / "bench_ladder.csv", rows, cmd)  # as it goes: nothing lost if interrupted
    plot_ladder(rows, out / "error_vs_time.png")
    write_csv(out / "bench_target.csv", target_rows(rows), cmd + "   (from bench_ladder.csv; rule: slip field "
              "at theta=5 within tol and onset within 1%; with 'late', total slip and wall torque at theta=20 within "
              "max(1%, 2 ensemble std) of the ensemble mean)")


def _meets(r, tol, late):
    ok = r.get("field_err_det", 1) <= tol and abs(r.get("onset_err", 1)) <= 0.01 * r.get("onset_theta_exact", 0)
    if late:
        ok = ok and r["total_slip20_dev"] <= max(0.01, 2 * r["ensemble_spread_total_slip"]) \
            and r["torque20_dev"] <= max(0.01, 2 * r["ensemble_spread_torque"])
    return ok


def target_rows(rows):
    """Fastest uniform-dtheta paper loop and fastest graded loop reaching each error target."""
    out = []
    for L in sorted({r["L"] for r in rows}):
        for tol, late in ((0.01, True), (0.01, False), (0.001, True), (0.001, False)):
            rs = [r for r in rows if r["L"] == L and r.get("role") == "ladder" and "seconds" in r and _meets(r, tol, late)]
            uni = [r for r in rs if r["method"] in ("fast", "direct")]
            gra = [r for r in rs if r["method"] == "graded"]
            best_u = min(uni, key=lambda r: r["seconds"]) if uni else None
            best_g = min(gra, key=lambda r: r["seconds"]) if gra else None
            row = dict(L=L, field_tol=tol, late=late)
            for name, b in (("uniform", best_u), ("graded", best_g)):
                if b is not None:
                    row.update({f"{name}_method": b["method"], f"{name}_dtheta": b["dtheta"],
                                f"{name}_grading": b.get("grading"), f"{name}_seconds": b["seconds"],
                                f"{name}_solves": b["solves"], f"{name}_field_err_det": b["field_err_det"],
                                f"{name}_total_slip20_dev": b["total_slip20_dev"], f"{name}_torque20_dev": b["torque20_dev"]})
            if best_u is not None and best_g is not None:
                row["speedup_graded_vs_uniform"] = best_u["seconds"] / best_g["seconds"]
            out.append(row)
    return out


def plot_ladder(rows, path):
    # imported here, not at the top: this file is also every benchmark's worker process, whose
    # peak memory is measured and must not include matplotlib's
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from linmodel import infra

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for L in sorted({r["L"] for r in rows}):
        for method in ("fast", "direct"):
            rs = [r for r in rows if r["L"] == L and r["method"] == method and r["role"] == "ladder" and "seconds" in r]
            if not rs:
                continue
            t = [r["seconds"] for r in rs]
            axes[0].loglog(t, [r["field_err_det"] for r in rs], "o-", label=f"L={L} {method}")
            axes[1].loglog(t, [max(r["total_slip20_dev"], 1e-6) for r in rs], "o-", label=f"L={L} {method}")
            spread = rs[0]["ensemble_spread_total_slip"]
            axes[1].axhline(max(2 * spread, 1e-6), ls=":", color=axes[1].lines[-1].get_color())
        rs = [r for r in rows if r["L"] == L and r["method"] == "graded" and "seconds" in r]
        if rs:
            t = [r["seconds"] for r in rs]
            axes[0].loglog(t, [r["field_err_det"] for r in rs], "^", mfc="none", label=f"L={L} graded")
            axes[1].loglog(t, [max(r["total_slip20_dev"], 1e-6) for r in rs], "^", mfc="none", label=f"L={L} graded")
    axes[0].set_title(r"slip field at $\theta$ = 5 (deterministic), rel. L2")
    axes[1].set_title(r"total slip at $\theta$ = 20 vs ensemble mean (dotted: 2 std)")
    for ax in axes:
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("error against the reference")
        ax.axhline(0.01, color="k", lw=0.6, ls="--")
        ax.legend(fontsize=7)
    fig.tight_layout()
    infra.save_figure(fig, path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}", flush=True)


def part_stress(out: Path, cmd: str):
    rows = []
    base = dict(L=30, mu=0.5, kt=0.1, alpha0=60.0, phig=-15.0)
    cases = [("kt", v) for v in (1e-6, 1e-4, 1e-2, 1.0)] + [("mu", v) for v in (1e-3, 0.1, 1.0, 10.0)] + \
            [("alpha0", v) for v in (45.0, 75.0, 85.0)] + [("phig", v) for v in (-30.0, 0.0, 29.0)]
    for name, v in cases:
        sc = dict(base, **{name: v})
        r = run_cfg(dict(scene=sc, theta_end=20.0, dtheta=1e-3))
        rows.append(dict(param=name, value=v, L=30, dtheta=1e-3, **_flat(r)))
        print(rows[-1], flush=True)
    for dt in (0.01, 0.1):
        r = run_cfg(dict(scene=base, theta_end=20.0, dtheta=dt))
        rows.append(dict(param="dtheta", value=dt, L=30, dtheta=dt, **_flat(r)))
    write_csv(out / "bench_stress.csv", rows, cmd)


def part_big(out: Path, cmd: str, big_L: int):
    """The large scene of the issue (L = 300, paper loop to theta = 20): time and peak memory;
    and Fig. 4's scene (L = 100, mu = 0.1), where over a thousand contacts slide in every step."""
    rows = []
    for sc in (dict(PAPER, L=big_L), dict(PAPER, mu=0.1)):
        r = run_cfg(dict(scene=sc, theta_end=20.0, dtheta=1e-4))
        row = dict(L=sc["L"], mu=sc["mu"], dtheta=1e-4, **_flat(r))
        if "summary" in r:
            row.update({k: r["summary"][k] for k in ("fast_response_columns", "fast_candidates_max",
                                                      "fast_rollbacks") if k in r["summary"]})
            row["steps_per_second"] = row["steps_computed"] / row["seconds"]
        print(row, flush=True)
        rows.append(row)
        write_csv(out / "bench_big.csv", rows, cmd)


def loop_on_grid(scene, grid):
    """Eta slips at the grid's last point and the number of solves (linmodel.graded.loop_on_grid)."""
    from linmodel.graded import loop_on_grid as run

    ops, Psi0, Psi = run(scene, grid)
    return (Psi - Psi0)[ops.lat.is_eta], len(grid)


def part_memory(out: Path, cmd: str):
    from linmodel import Scene, simulate

    sc = Scene(**dict(PAPER, L=30))
    end, coarse, fine = 5.0, 4e-3, 1.25e-4
    ref_res = simulate(sc, theta_end=end, dtheta=fine / 4, snapshots=[end])
    ref = (ref_res.state(end).Psi - ref_res.Psi0)[ref_res.ops.lat.is_eta]
    on = ref_res.onset_theta_exact

    def steps(h, a, b):  # the paper loop's grid k h, for a < k h < b
        k = np.arange(math.floor(a / h) + 1, math.ceil(b / h - 1e-9))
        return k * h

    def grid(h1, h2, ts):  # steps h1 from the onset to ts, then h2 from ts to the end
        return np.r_[steps(h1, on, ts), ts, steps(h2, ts, end), end]

    f_fine, _ = loop_on_grid(sc, np.r_[steps(fine, on, end), end])
    rows = []
    runs = [(ts, order, h) for ts in (2.3, 2.5, 3.0, 4.0, 4.5, 4.9, 4.98)
            for order, h in (("coarse then fine", (coarse, fine)), ("fine then coarse", (fine, coarse)))]
    runs += [(None, f"uniform {h:g}", (h, h)) for h in (coarse, fine)]
    for ts, order, (h1, h2) in runs:
        f, n = loop_on_grid(sc, grid(h1, h2, 3.0 if ts is None else ts))
        rows.append(dict(L=30, switch_theta=ts, order=order, coarse=coarse, fine=fine, solves=n,
                         field_err_theta5=rel(f, ref), diff_vs_uniform_fine=rel(f, f_fine)))
        print(rows[-1], flush=True)
    write_csv(out / "bench_memory.csv", rows, cmd + f"   (reference: fast loop at dtheta {fine / 4:g})")


def part_adaptive(out: Path, cmd: str):
    """A method tried and not kept: dtheta driven by the Coulomb overshoot. After each solve the
    next step is ``min(hmax, 2 h, h tau / overshoot)`` with overshoot = max(k_t |T| + mu N) before
    eq. (14)'s update; held against uniform steps of hmax, at L = 30, field at theta = 5."""
    from linmodel import Scene, simulate
    from linmodel.coulomb import onset_per_contact, slip_update
    from linmodel.equilibrium import initial_state, linear_response
    from linmodel.operators import build_operators
    from linmodel.solver import LinearSolver
    from linmodel.stepping import StepContext

    sc = Scene(**dict(PAPER, L=30))
    end = 5.0
    ref_res = simulate(sc, theta_end=end, dtheta=3.125e-5, snapshots=[end])
    ref = (ref_res.state(end).Psi - ref_res.Psi0)[ref_res.ops.lat.is_eta]
    ops = build_operators(sc)
    st = initial_state(ops)
    lin = LinearSolver(ops.K, "splu")
    q1 = linear_response(ops, lin.solve)
    on = float(onset_per_contact(st.N0, ops.BN @ q1, ops.BT @ q1, sc.mu, sc.kt).min())
    ctx = StepContext(ops, lin, 1.0)
    rows = []
    for hmax in (0.05, 0.004):
        for tau in (0.1, 0.03, 0.01, 0.003, None):  # None: uniform steps of hmax from the onset
            Psi, th, h, n = st.Psi0.copy(), on, (hmax if tau is None else 1e-4), 0
            while True:
                _, N, T = ctx.solve_state(th, Psi)
                n += 1
                _, dPsi, _ = slip_update(N, T, ops.sgn, sc.mu, sc.kt)
                Psi = Psi + dPsi
                if th >= end - 1e-12:
                    break
                if tau is not None:
                    o = float((sc.kt * np.abs(T) - np.maximum(-sc.mu * N, 0)).max(initial=0.0))
                    h = max(1e-6, min(hmax, 2 * h, h * tau / o) if o > 0 else min(hmax, 2 * h))
                th = min(th + h, end)
            rows.append(dict(L=30, hmax=hmax, tau=tau, solves=n,
                             field_err_theta5=rel((Psi - st.Psi0)[ops.lat.is_eta], ref)))
            print(rows[-1], flush=True)
    write_csv(out / "bench_adaptive.csv", rows, cmd + "   (tau empty: uniform steps of hmax)")


def solver_worker(cfg: dict) -> dict:
    """Time one solver configuration on the paper scene's reduced stiffness at size L."""
    import resource

    import scipy.sparse.linalg as spla

    from linmodel import Scene
    from linmodel.operators import build_operators

    K = build_operators(Scene(**dict(PAPER, L=cfg["L"]))).K.tocsc()
    rng = np.random.default_rng(0)
    b, B = rng.standard_normal(K.shape[0]), rng.standard_normal((K.shape[0], 64))
    t = time.perf_counter()
    if cfg["solver"] == "splu":
        lu = spla.splu(K, permc_spec=cfg["ordering"], diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        solve, nnz = lu.solve, lu.L.nnz + lu.U.nnz
    else:
        from sksparse.cholmod import cholesky

        f = cholesky(K, mode=cfg["ordering"])
        solve, nnz = f, f.L().nnz
    t_fact = time.perf_counter() - t
    one, many = [], []
    for _ in range(cfg.get("repeats", 15)):
        t = time.perf_counter()
        x = solve(b)
        one.append(time.perf_counter() - t)
    for _ in range(3):
        t = time.perf_counter()
        solve(B)
        many.append(time.perf_counter() - t)
    return dict(n=K.shape[0], factor_s=t_fact, solve_ms=1e3 * float(np.median(one)),
                solve64_ms_per_rhs=1e3 * float(np.median(many)) / 64, factor_nnz=int(nnz),
                residual=float(np.linalg.norm(K @ x - b) / np.linalg.norm(b)),
                peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def part_solvers(out: Path, cmd: str, sizes=(30, 100, 300)):
    from linmodel.solver import have_cholmod

    confs = [("splu", o) for o in ("MMD_AT_PLUS_A", "COLAMD", "MMD_ATA")]
    confs += [("cholmod", m) for m in ("simplicial", "supernodal")] if have_cholmod() else []
    rows = []
    for L in sizes:
        for solver, ordering in confs:
            if L >= 300 and ordering == "MMD_ATA":
                continue  # minutes to factorize; it loses at L = 100 already
            p = subprocess.run([sys.executable, __file__, "--solver-worker", json.dumps(dict(L=L, solver=solver, ordering=ordering))],
                               capture_output=True, text=True)
            r = json.loads(p.stdout.strip().splitlines()[-1]) if p.returncode == 0 else dict(error=p.stderr.strip()[-300:])
            rows.append(dict(L=L, solver=solver, ordering=ordering, **r))
            print(rows[-1], flush=True)
            write_csv(out / "bench_solvers.csv", rows, cmd)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker")
    ap.add_argument("--solver-worker")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--parts", default="solvers,speed,ladder,memory,adaptive,stress,big")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ladder-sizes", default="30,100")
    ap.add_argument("--ensemble", type=int, default=6, help="perturbed reference runs per size")
    ap.add_argument("--reuse-reference", action="store_true",
                    help="ladder: reuse saved reference/ensemble runs of the same configuration")
    ap.add_argument("--big-L", type=int, default=300, help="L of the large stress run (0: skip)")
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(worker(json.loads(a.worker)), default=float))
        return
    if a.solver_worker:
        print(json.dumps(solver_worker(json.loads(a.solver_worker)), default=float))
        return
    cmd = "python benchmarks/bench_model.py " + " ".join(sys.argv[1:])
    out = Path(a.out)
    tmp = out / "_arrays"
    tmp.mkdir(parents=True, exist_ok=True)
    parts = a.parts.split(",")
    if "speed" in parts:
        part_speed(out, cmd, a.repeats, tmp)
    if "plot" in parts:  # redraw error_vs_time.png from the committed bench_ladder.csv
        import pandas as pd

        df = pd.read_csv(out / "bench_ladder.csv", comment="#")
        plot_ladder([{k: v for k, v in r.items() if not (isinstance(v, float) and np.isnan(v))}
                     for r in df.to_dict("records")], out / "error_vs_time.png")
    if "ladder" in parts:
        part_ladder(out, cmd, tmp, sizes=tuple(int(x) for x in a.ladder_sizes.split(",")), ensemble=a.ensemble,
                    reuse=a.reuse_reference)
    if "stress" in parts:
        part_stress(out, cmd)
    if "memory" in parts:
        part_memory(out, cmd)
    if "adaptive" in parts:
        part_adaptive(out, cmd)
    if "solvers" in parts:
        part_solvers(out, cmd)
    if "big" in parts and a.big_L:
        part_big(out, cmd, a.big_L)


if __name__ == "__main__":
    main()
