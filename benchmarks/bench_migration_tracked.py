"""Migration of shear zones against mu at the paper's step, with each zone followed (issue 27).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_migration_tracked.py [--mus 0.1,0.2,0.3,0.5,0.7,1.0]

The paper's scene (L = 100, k_t = 0.1, alpha0 = 60, phi_g = -15) at dtheta = 1e-4, theta 0-20, the
eta-slip field every 0.25. Each mu is run four times, as physically equivalent variants whose
spread is the error bar (they reach the late chaos, unlike a 1e-12 round-off change of Psi0;
``comparisons.variants``): the paper's rigid walls; elastic walls as stiff as the DEM's
(``k_w = 100 k_n``); the rigid walls with every contact's line of centres turned at random by
``DIRECTION_PERTURBATION`` (seeds 1 and 2). Every window ends before the first tension (the first
contact with N > 0, past which the linear model no longer holds).

Per run (``linmodel.zones.tracked_zone_measures`` and ``triangle_width``): the zones followed from
window to window, so that a zone's motion across its axis, its growth along its axis and the
birth of new zones are three numbers; the tilt beta of the growing zones; and Sec. 3's quantity,
the width of the triangular regions of accumulated slip at the last window before the first
tension. Per mu (``bench_migration_tracked.csv``): the mean and the sample std over the four
variants, beta_c(mu') of eq. (33), and the pattern-shift drift of ``zone_measures`` beside the
tracked motion. The runs' arrays go to ``--arrays`` (not committed) and are reused.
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
sys.path[:0] = [str(HERE.parent), str(HERE)]
from bench_model import write_csv  # noqa: E402  (the project's CSV convention)

SNAP_EVERY = 0.25
THETA_END = 20.0
PAPER = dict(L=100, kt=0.1, alpha0=60.0, phig=-15.0)


def variants():
    from comparisons.variants import DIRECTION_PERTURBATION

    return [("rigid", {}, 0.0, 0), ("k_w = 100", dict(kw=100.0), 0.0, 0),
            ("turned, seed 1", {}, DIRECTION_PERTURBATION, 1), ("turned, seed 2", {}, DIRECTION_PERTURBATION, 2)]


def worker(cfg: dict) -> dict:
    """One run; its eta-slip field every SNAP_EVERY and the tension history to cfg['save']."""
    from linmodel import Scene, simulate

    sc = Scene(**cfg["scene"])
    snaps = list(np.round(np.arange(SNAP_EVERY, cfg["theta_end"] + 1e-9, SNAP_EVERY), 10))
    t = time.perf_counter()
    r = simulate(sc, theta_end=cfg["theta_end"], dtheta=cfg["dtheta"], snapshots=snaps, stress=False,
                 direction_perturbation=cfg["turn"], seed=cfg["seed"])
    sec = time.perf_counter() - t
    e = r.ops.lat.is_eta
    ci, cj = r.ops.lat.contact_ij()
    slip = np.stack([(r.state(th).Psi - r.Psi0)[e] for th in snaps])
    h = r.history
    tens = h.loc[h["n_tension"] > 0, "theta"]
    np.savez_compressed(cfg["save"], theta=np.array(snaps), slip=slip, i=ci[e], j=cj[e], L=sc.L)
    return dict(seconds=sec, onset=r.onset_theta, first_tension=float(tens.iloc[0]) if len(tens) else None,
                kernel=r.summary.get("kernel"))


def run(cfg: dict) -> dict:
    side = Path(cfg["save"]).with_suffix(".json")
    if side.exists() and Path(cfg["save"]).exists():
        rec = json.loads(side.read_text())
        if rec.get("cfg") == cfg:
            return rec["result"]
    p = subprocess.run([sys.executable, __file__, "--worker", json.dumps(cfg)], capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"run failed: {cfg}\n{p.stderr[-2000:]}")
    r = json.loads(p.stdout.strip().splitlines()[-1])
    side.write_text(json.dumps(dict(cfg=cfg, result=r)))
    return r


def measure(path: Path, res: dict, h: float) -> dict:
    from linmodel.zones import tracked_zone_measures, triangle_width, zone_measures

    d = np.load(path)
    theta, slip, i, j, L = d["theta"], d["slip"], d["i"], d["j"], int(d["L"])
    stop = res["first_tension"] if res["first_tension"] is not None else float(theta[-1])
    last = int(np.searchsorted(theta, stop, side="right")) - 1  # the last field before the first tension
    tracked, _ = tracked_zone_measures(theta, slip, i, j, L, h, theta_stop=stop)
    k = int(round(1.0 / SNAP_EVERY))
    width, n_tri, own = triangle_width(slip[last], slip[last] - slip[last - k], i, j, L)
    shift, _ = zone_measures(theta[: last + 1], slip[: last + 1], i, j, L, h)
    return dict(theta_stop=stop, **{f"tracked_{k_}": v for k_, v in tracked.items() if k_ != "theta_stop"},
                triangle_width=width, n_triangles=n_tri, zone_width=own,
                shift_drift_late=shift["drift_late"], shift_migration_distance=shift["migration_distance"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker")
    ap.add_argument("--mus", default="0.1,0.2,0.3,0.5,0.7,1.0")
    ap.add_argument("--dtheta", type=float, default=1e-4)
    ap.add_argument("--L", type=int, default=PAPER["L"], help="lattice size (a smaller one for a quick look)")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--arrays", default=str(HERE / "results" / "_arrays" / "migration_tracked"))
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(worker(json.loads(a.worker)), default=float))
        return
    import pandas as pd

    from linmodel.reduced import beta_c, mu_prime

    cmd = "OPENBLAS_NUM_THREADS=1 python benchmarks/bench_migration_tracked.py " + " ".join(sys.argv[1:])
    arrays = Path(a.arrays)
    arrays.mkdir(parents=True, exist_ok=True)
    h = np.sqrt(PAPER["kt"] / 2) / np.sin(np.radians(PAPER["alpha0"]))  # h' of eq. (21)
    rows = []
    for mu in [float(x) for x in a.mus.split(",")]:
        for label, extra, turn, seed in variants():
            name = f"mu{mu:g}_{label.replace(' ', '').replace(',', '_').replace('=', '')}"
            cfg = dict(scene=dict(PAPER, L=a.L, mu=mu, **extra), theta_end=THETA_END, dtheta=a.dtheta, turn=turn, seed=seed,
                       save=str(arrays / f"{name}.npz"))
            res = run(cfg)
            row = dict(mu=mu, variant=label, onset=res["onset"], first_tension=res["first_tension"],
                       seconds=res["seconds"], **measure(Path(cfg["save"]), res, h))
            rows.append(row)
            print(json.dumps(row, default=float), flush=True)
        write_csv(Path(a.out) / "bench_migration_tracked_runs.csv", rows, cmd)
    df = pd.DataFrame(rows)
    keys = [c for c in df.columns if c.startswith(("tracked_", "triangle_", "shift_")) or c in ("first_tension",)]
    agg = []
    for mu, g in df.groupby("mu"):
        mup = mu_prime(mu, PAPER["kt"])
        row = dict(mu=mu, mu_prime=mup, beta_c=beta_c(mup), n_variants=len(g))
        for k in keys:
            v = pd.to_numeric(g[k], errors="coerce")
            row[k] = float(v.mean())
            row[k + "_std"] = float(v.std(ddof=1)) if v.notna().sum() > 1 else np.nan
        row["tilt_over_beta_c"] = row["tracked_beta"] / row["beta_c"]
        agg.append(row)
    write_csv(Path(a.out) / "bench_migration_tracked.csv", agg, cmd)


if __name__ == "__main__":
    main()
