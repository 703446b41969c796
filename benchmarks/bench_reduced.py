"""Sec. 4 of the paper against the full lattice model (issue 16). One heavy process at a time.

Parts (``--parts``, comma-separated):

runs       full-model runs for the migration study: L = 100, k_t = 0.1, mu in --mus, round-off
           ensemble members (``psi0_perturbation=1e-12, seed=k``), theta 0..20, slip field every
           0.25 in theta; saved to ``<out>/_arrays/migration/`` (not committed), reused when
           the same configuration was saved before.
migration  the zone measures of each saved run (linmodel.zones): tilt of growing zones,
           migration rate, early drift; ``bench_migration_runs.csv`` (one row per run) and
           ``bench_migration.csv`` (mean and spread per mu and dtheta).
onset      onset per depth, full against reduced (theta_c = -N'^0), as k_t -> 0 at fixed mu'.
limit      the reduced solver's slip field against the full model's as k_t -> 0 at fixed mu'
           (fixed L, and L scaled as 1/sqrt(k_t)); the error exponent in eps = sqrt(k_t).
limit_fixed  the same on ``walls='fixed'`` scenes (the reduced wall conditions' exact lowest order):
           ``bench_reduced_limit_fixed.csv``.
zone       eq. (29): a prescribed straight slip line in the full model, the decay of its field
           with distance from the tip, the screened region and the direction of largest nu.E'.
stability  eqs. (31)-(34): the critical state of eq. (27) perturbed at slope beta, the threshold
           against eq. (33), and growth above it only.
fullstability  eqs. (31)-(34) in the full model: its critical state on a torus of the scene's
           lattice (linmodel.periodic), the band added as extra slip, the threshold against eq.
           (33) over beta and the full loop's growth at fixed theta: ``bench_reduced_fullstability.csv``.
figures    PNGs into docs/reduced_model/ from the committed CSVs.

Results: ``<out>/bench_<name>.csv`` with the exact command, date and machine in a comment header.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
# this checkout's packages first, whatever the venv has installed in editable mode
sys.path[:0] = [str(HERE.parent), str(HERE)]
from bench_model import write_csv  # noqa: E402  (the project's CSV convention)

SNAP_EVERY = 0.25
THETA_END = 20.0


# ---------------------------------------------------------------------------- full-model runs
def run_worker(cfg: dict) -> dict:
    """One full-model run; the eta-slip field every SNAP_EVERY saved to cfg['save']."""
    from linmodel import Scene, simulate

    sc = Scene(**cfg["scene"])
    snaps = list(np.round(np.arange(SNAP_EVERY, cfg["theta_end"] + 1e-9, SNAP_EVERY), 10))
    t = time.perf_counter()
    r = simulate(sc, theta_end=cfg["theta_end"], dtheta=cfg["dtheta"], snapshots=snaps, stress=False,
                 psi0_perturbation=cfg.get("perturb", 0.0), seed=cfg.get("seed", 0))
    sec = time.perf_counter() - t
    e = r.ops.lat.is_eta
    ci, cj = r.ops.lat.contact_ij()
    slip = np.stack([(r.state(th).Psi - r.Psi0)[e] for th in snaps])
    h = r.history
    tens = h.loc[h["n_tension"] > 0, "theta"]
    np.savez_compressed(cfg["save"], theta=np.array(snaps), slip=slip, i=ci[e], j=cj[e], L=sc.L,
                        hist_theta=h["theta"].to_numpy(), n_tension=h["n_tension"].to_numpy())
    return dict(seconds=sec, onset=r.onset_theta, first_tension=float(tens.iloc[0]) if len(tens) else None,
                n_slipped=r.summary["n_slipped_total"], stepper=r.summary["stepper"])


def run_cfg(cfg: dict) -> dict:
    side = Path(cfg["save"]).with_suffix(".json")
    if side.exists() and Path(cfg["save"]).exists():
        rec = json.loads(side.read_text())
        if rec.get("cfg") == cfg:
            return {**rec["result"], "reused": True}
    p = subprocess.run([sys.executable, __file__, "--worker", json.dumps(cfg)], capture_output=True, text=True)
    if p.returncode != 0:
        return dict(error=(p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1])
    r = json.loads(p.stdout.strip().splitlines()[-1])
    side.write_text(json.dumps(dict(cfg=cfg, result=r)))
    return r


def migration_cfgs(mus, seeds, dthetas, L=100):
    for dth in dthetas:
        for mu in mus:
            for seed in seeds:
                yield dict(scene=dict(L=L, mu=mu, kt=0.1, alpha0=60.0, phig=-15.0), theta_end=THETA_END,
                           dtheta=dth, perturb=1e-12, seed=seed)


def part_runs(arrays: Path, plan):
    arrays.mkdir(parents=True, exist_ok=True)
    for cfg in plan:
        sc = cfg["scene"]
        cfg["save"] = str(arrays / f"L{sc['L']}_mu{sc['mu']:g}_dt{cfg['dtheta']:g}_s{cfg['seed']}.npz")
        r = run_cfg(cfg)
        print(json.dumps(dict(mu=sc["mu"], dtheta=cfg["dtheta"], seed=cfg["seed"], **r)), flush=True)


def part_onset(out: Path, cmd: str, mup=2.236, kts=(0.1, 0.01, 0.001, 1e-4), L=30):
    from linmodel.reduced.checks import onset_by_depth, scene_at
    from linmodel.reduced.operators import reduced_grid, reduced_operators
    from linmodel.reduced.solver import reduced_onset

    rows = []
    for kt in kts:
        sc = scene_at(mup, kt, L=L)
        by_depth, first, first_in = onset_by_depth(sc, depths=(1, 2, 4, 8, 16))
        g = reduced_grid(sc, refine=1)
        th_red, _ = reduced_onset(reduced_operators(g))
        inner = (g.ec_i >= 3) & (g.ec_j >= 3) & (g.ec_i <= sc.L - 4)
        for r in by_depth:
            m = inner & (np.abs(g.ec_depth - r["depth"]) < 1e-9)
            rows.append(dict(mu_prime=mup, kt=kt, eps=np.sqrt(kt), L=L, **r,
                             reduced_ratio_median=float(np.median((th_red / -g.N0p)[m])),
                             first_depth=first["depth"], first_dir=first["dir"]))
    write_csv(out / "bench_reduced_onset.csv", rows, cmd)


def part_limit(out: Path, cmd: str, mup=2.236, kts=(0.1, 0.03, 0.01, 0.003, 0.001), L=30, fractions=(1.5, 2.0, 3.0),
               walls="sliding", name="bench_reduced_limit.csv"):
    """``walls='fixed'`` (part ``limit_fixed``): the scenes whose lowest order the reduced model's
    wall conditions are exactly (linmodel.reduced.operators), to set against the sliding walls'."""
    from linmodel.reduced.checks import power_law_exponent, scene_at, slip_field_errors

    rows = []
    for scaled in (False, True):
        for kt in kts:
            LL = int(round(L * np.sqrt(0.1 / kt))) if scaled else L
            if LL > 200:
                continue
            t = time.perf_counter()
            for r in slip_field_errors(scene_at(mup, kt, L=LL, walls=walls), fractions=fractions, steps_per_unit=1000):
                rows.append(dict(family="L ~ 1/sqrt(k_t)" if scaled else "fixed L", walls=walls, mu_prime=mup, kt=kt,
                                 eps=np.sqrt(kt), L=LL, seconds=time.perf_counter() - t, **r))
            print(rows[-1], flush=True)
    for fam in ("fixed L", "L ~ 1/sqrt(k_t)"):
        for f in fractions:
            sel = [r for r in rows if r["family"] == fam and r["f"] == f]
            if len(sel) >= 2:
                for key in ("err_interior", "err_all"):
                    p = power_law_exponent([r["eps"] for r in sel], [r[key] for r in sel])
                    rows.append(dict(family=fam, walls=walls, f=f, fit=f"exponent of {key} in eps", exponent=p))
    write_csv(out / name, rows, cmd)


def part_zone(out: Path, cmd: str, mups=(0.25, 0.5, 1.0, 2.236, 4.0)):
    from linmodel import Scene
    from linmodel.reduced.checks import field_decay, reduced_slip_line_field, screening, slip_line_field

    rows = []
    for kt, L, i0, jt in ((0.1, 100, 30, 30), (0.1, 200, 60, 60), (0.025, 200, 60, 60)):
        sc = Scene(L=L, kt=kt, mu=0.5)
        f = slip_line_field(sc, i0, jt)
        fr = reduced_slip_line_field(sc, i0, jt, form="eq27")
        for r_max in (6.0, 10.0):
            p, amp, bins = field_decay(f, 2.0, r_max)
            pr, ampr, _ = field_decay(fr, 2.0, r_max)
            rows.append(dict(what="decay", kt=kt, L=L, i0=i0, j_tip=jt, line_rows=f["n_line"], r_min=2.0, r_max=r_max,
                             exponent=p, amplitude_over_eq29=amp, exponent_eq27_solver=pr,
                             amplitude_eq27_solver=ampr))
            print(rows[-1], flush=True)
            if r_max == 10.0 and L == 200 and kt == 0.1:
                for b in bins:
                    rows.append(dict(what="decay bins", kt=kt, L=L, r=b["r"], E_rms=b["E_rms"], E_eq29=b["E_eq29"]))
        for mup in mups:
            sres = screening(f, mup, 2.0, 8.0)
            rows.append(dict(what="screening", kt=kt, L=L, i0=i0, j_tip=jt, mu_prime=mup, **sres))
    write_csv(out / "bench_reduced_zone.csv", rows, cmd)


def part_stability(out: Path, cmd: str, mups=(0.5, 1.0, 2.236, 4.0)):
    from linmodel.reduced import beta_c, stability_threshold
    from linmodel.reduced.checks import critical_state_growth, critical_state_threshold

    rows = []
    for mup in mups:
        thr_c = float(stability_threshold(beta_c(mup), mup))
        lx = max(64.0, 4 * thr_c * 2.0 * np.sqrt(2 * np.pi))  # a band can exceed every threshold shown
        nx = int(4 * lx)
        for b in np.linspace(0.05, 0.95, 19) * mup:
            rows.append(dict(what="threshold", mu_prime=mup, beta=b, beta_c=beta_c(mup),
                             threshold=critical_state_threshold(b, mup, nx=nx, ny=256, lx=lx),
                             threshold_eq33=float(stability_threshold(b, mup))))
        for fac in (0.9, 0.99, 1.01, 1.1):
            rows.append(dict(what="growth at beta_c", mu_prime=mup, beta=beta_c(mup), ratio_over_threshold=fac,
                             growth=critical_state_growth(beta_c(mup), mup, fac * thr_c, nx=min(nx, 512), ny=128, lx=lx)))
        print(rows[-1], flush=True)
    write_csv(out / "bench_reduced_stability.csv", rows, cmd)


def part_fullstability(out: Path, cmd: str, mups=(1.0, 2.236), kt=0.1, width=2.0, n_i=96, n_j=128,
                       fracs=(-0.5, -0.25, 0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95, 1.1, 1.25),
                       over=1.5,
                       conv=((0.1, 2.0, 64, 128), (0.1, 4.0, 128, 128), (0.03, 2.0, 64, 232), (0.03, 4.0, 128, 232),
                             (0.01, 2.0, 64, 405), (0.01, 4.0, 128, 405)), conv_at=((2.236, None), (1.0, 0.75)),
                       scan_kts=(0.1, 0.01)):
    """eqs. (31)-(34) in the full model: its critical state on a torus of the scene's lattice
    (linmodel.periodic, k_t and alpha0 of the scene, mu = mu' sqrt(k_t/2)), the band of slope beta
    added as extra slip, the threshold (two equilibrium solves) and the full loop at fixed theta
    from a perturbation of peak/mean ``over / beta_c^2`` (eq. (34)'s minimum times ``over``), for
    every beta of the grid ``fracs mu'`` and beta_c, at each k_t of ``scan_kts`` (the torus' height
    scaled as ``1/sqrt(k_t)``, so the same in eta'); at beta_c also the loop at 0.9-1.1 of the
    full model's own threshold, and the threshold as k_t -> 0 and with a wider band (``conv``:
    ``(k_t, width, n_i, n_j)``) at each ``conv_at`` ``(mu', beta / mu')`` (None: beta_c)."""
    from linmodel.reduced import band_gain, beta_c, stability_threshold
    from linmodel.reduced.checks import (
        critical_state_growth,
        critical_state_threshold,
        full_band_torus,
        full_critical_state_growth,
        full_critical_state_threshold,
        lattice_band,
        scene_at,
    )
    from linmodel.solver import LinearSolver

    def case(mup, kt, b, width, n_i, n_j):
        t = time.perf_counter()
        ops, be = full_band_torus(scene_at(mup, kt), b, n_i=n_i, n_j=n_j)
        band = lattice_band(ops, be, width)
        lin = LinearSolver(ops.K)
        thr = full_critical_state_threshold(ops, band, solver=lin)
        inside = 0 < be < mup  # eq. (33) gives a threshold here only; the FFT box needs beta > 0
        fft = critical_state_threshold(be, mup, nx=4 * n_i, ny=256, lx=float(n_i), width=width) if be > 0 else np.nan
        row = dict(mu_prime=mup, kt=kt, eps=np.sqrt(kt), width=width, n_i=n_i, n_j=n_j, shift=ops.shift,
                   beta=be, beta_c=beta_c(mup), threshold_full=thr["threshold"],
                   threshold_eq33=float(stability_threshold(be, mup)) if inside else np.inf, threshold_eq27_fft=fft,
                   peak_over_mean_max=float(band.max() / band.mean()), gain_eq32=float(band_gain(be, mup)),
                   m_uniform=thr["m_uniform_min"], xi_base_margin=thr["xi_base_margin"])
        return ops, band, lin, row, t

    rows = []
    for mup, kt_s in [(m, k) for k in scan_kts for m in mups]:
        bc = beta_c(mup)
        R = over / bc**2
        nj = int(round(n_j * np.sqrt(kt / kt_s)))
        for b in sorted(list(np.array(fracs) * mup) + [bc]):
            ops, band, lin, row, t = case(mup, kt_s, b, width, n_i, nj)
            g = full_critical_state_growth(ops, band, R, solver=lin)
            G = row["gain_eq32"]
            rows.append(dict(what="beta scan", ratio=R, **row, **g,
                             grows_eq33=bool(row["threshold_eq33"] < R), grows_full_threshold=bool(row["threshold_full"] < R),
                             rate_eq32=(1 + G) / 2 if row["threshold_eq33"] < R else 1.0,
                             growth_eq27_fft=critical_state_growth(row["beta"], mup, R, nx=4 * n_i, ny=128, lx=float(n_i),
                                                                   width=width) if row["beta"] > 0 else np.nan,
                             seconds=time.perf_counter() - t))
            print({k: rows[-1][k] for k in ("mu_prime", "kt", "beta", "threshold_full", "threshold_eq33", "rate",
                                            "growth")}, flush=True)
    for mup in mups:
        ops, band, lin, row, t = case(mup, kt, beta_c(mup), width, n_i, n_j)
        for fac in (0.9, 0.99, 1.01, 1.1):
            g = full_critical_state_growth(ops, band, fac * row["threshold_full"], solver=lin)
            rows.append(dict(what="growth at beta_c", ratio=fac * row["threshold_full"], ratio_over_threshold=fac, **row,
                             **g, seconds=time.perf_counter() - t))
    for mup, frac in conv_at:
        for kt_c, w, ni, nj in conv:
            ops, band, lin, row, t = case(mup, kt_c, beta_c(mup) if frac is None else frac * mup, w, ni, nj)
            R = 1.2 * row["threshold_eq33"]  # above eq. (33)'s threshold and within what the band can reach
            g = full_critical_state_growth(ops, band, R, solver=lin)
            rows.append(dict(what="convergence", beta_over_mu_prime=frac or np.nan, ratio=R, **row, **g,
                             rate_eq32=(1 + row["gain_eq32"]) / 2, seconds=time.perf_counter() - t))
        print({k: rows[-1][k] for k in ("kt", "width", "beta", "threshold_full", "threshold_eq33", "rate", "seconds")},
              flush=True)
    write_csv(out / "bench_reduced_fullstability.csv", rows, cmd)


def part_migration(out: Path, cmd: str, arrays: Path):
    import pandas as pd

    from linmodel.reduced import beta_c, mu_prime
    from linmodel.zones import zone_measures

    h = np.sqrt(0.1 / 2) / np.sin(np.radians(60))
    rows = []
    for f in sorted(arrays.glob("*.npz")):
        side = f.with_suffix(".json")
        if not side.exists():
            continue
        rec = json.loads(side.read_text())
        cfg, res = rec["cfg"], rec["result"]
        d = np.load(f)
        m, _ = zone_measures(d["theta"], d["slip"], d["i"], d["j"], int(d["L"]), h)
        mu = cfg["scene"]["mu"]
        rows.append(dict(mu=mu, mu_prime=mu_prime(mu, 0.1), beta_c=beta_c(mu_prime(mu, 0.1)), dtheta=cfg["dtheta"],
                         seed=cfg["seed"], onset=res["onset"], first_tension=res["first_tension"],
                         seconds=res["seconds"], **m))
    write_csv(out / "bench_migration_runs.csv", rows, cmd)
    df = pd.DataFrame(rows)
    keys = ["theta_zones", "beta_early", "beta_late", "drift_early", "drift_late", "migration_distance", "ell_growth",
            "migration_per_length", "n_zones_late"]
    agg = []
    for (mu, dth), g in df.groupby(["mu", "dtheta"]):
        row = dict(mu=mu, mu_prime=g["mu_prime"].iloc[0], beta_c=g["beta_c"].iloc[0], dtheta=dth, n_runs=len(g))
        for k in keys:
            row[k] = g[k].mean()
            row[k + "_std"] = g[k].std(ddof=1) if len(g) > 1 else np.nan
        agg.append(row)
    write_csv(out / "bench_migration.csv", agg, cmd)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--parts", default="runs,migration,onset,limit,zone,stability,figures")
    ap.add_argument("--mus", default="0.1,0.2,0.3,0.5,0.7,1.0")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--dthetas", default="1e-3", help="wall steps of the migration runs")
    ap.add_argument("--check", default="", help="extra runs 'dtheta:mu,mu:seed,seed' to test dtheta-insensitivity")
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(run_worker(json.loads(a.worker)), default=float))
        return
    cmd = "python benchmarks/bench_reduced.py " + " ".join(sys.argv[1:])
    out = Path(a.out)
    arrays = out / "_arrays" / "migration"
    parts = a.parts.split(",")
    mus = [float(x) for x in a.mus.split(",")]
    seeds = [int(x) for x in a.seeds.split(",")]
    dthetas = [float(x) for x in a.dthetas.split(",")]
    if "runs" in parts:
        plan = list(migration_cfgs(mus, seeds, dthetas))
        for chk in filter(None, a.check.split(";")):
            dth, cm, cs = chk.split(":")
            plan += list(migration_cfgs([float(x) for x in cm.split(",")], [int(x) for x in cs.split(",")],
                                        [float(dth)]))
        part_runs(arrays, plan)
    if "migration" in parts:
        part_migration(out, cmd, arrays)
    if "onset" in parts:
        part_onset(out, cmd)
    if "limit" in parts:
        part_limit(out, cmd)
    if "limit_fixed" in parts:
        part_limit(out, cmd, walls="fixed", name="bench_reduced_limit_fixed.csv")
    if "zone" in parts:
        part_zone(out, cmd)
    if "stability" in parts:
        part_stability(out, cmd)
    if "fullstability" in parts:
        part_fullstability(out, cmd)
    if "figures" in parts:
        from reduced_figures import make_figures

        for p in make_figures(out, HERE.parent / "docs" / "reduced_model"):
            print(p)


if __name__ == "__main__":
    main()
