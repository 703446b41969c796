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
zone       eq. 29: a prescribed straight slip line in the full model, the decay of its field
           with distance from the tip, the screened region and the direction of largest nu.E'.
stability  eqs. 31-34: the critical state of eq. 27 perturbed at slope beta, the threshold
           against eq. 33, and growth above it only.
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
from bench_model import header, write_csv  # noqa: E402  (the project's CSV convention)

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


if __name__ == "__main__":
    main()
