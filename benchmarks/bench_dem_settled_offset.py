"""When does the DEM's pre-onset T leave the model's: with the turn (a lag, a stiffness) or at the
start (a remainder of the settling locked into the shear springs when friction is switched on)?

Runs each engine on the scene (L = 100, mu = 0.1: before the onset the T field does not depend on
mu) from theta = 0 to --theta-end with snapshots early in the turn (--snapshots), at --factor of
the default rate (an eighth: the rate ladder's slowest, where what is left of T's difference is
not dynamic), each engine's comparison protocol otherwise, and LIGGGHTS also settled to each
tolerance of --liggghts-settle-tols. One row per run and snapshot: the relative L2 difference of
T to the model's, its RMS in m g (an offset that does not grow with theta is there from the
start), and the cosine of the difference to the same run's at the last snapshot (1: the same
field all along).

    .venv/bin/python benchmarks/bench_dem_settled_offset.py --cache /work/cache-paper --out benchmarks/results/dem_settled_offset_L100.csv
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_dem_onset import write_table

import dem_reference
from comparisons.mapping import dem_fields
from linmodel import Scene, simulate

FIELDS = ["engine", "settle_tol", "rate_factor", "theta", "T_rel_l2", "T_rms_diff", "cosine_to_last", "wall_seconds"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.1)
    ap.add_argument("--snapshots", default="0.01,0.03,0.1,0.4")
    ap.add_argument("--factor", type=float, default=0.125, help="rate factor against the default rate")
    ap.add_argument("--engines", default="yade,liggghts")
    ap.add_argument("--liggghts-settle-tols", default="1e-5,1e-7",
                    help="LIGGGHTS' settling tolerances (1e-5: the protocol's default, 1e-7: its comparison protocol's)")
    ap.add_argument("--cache", type=Path, default=None, help="keep the DEM runs here (a rerun reuses them)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    sc = Scene(L=a.L, mu=a.mu)
    thetas = tuple(float(t) for t in a.snapshots.split(","))
    model = simulate(sc, theta_end=thetas[-1], dtheta=1e-4, snapshots=[0.0, *thetas])
    base = dem_reference.default_protocol(sc)
    rows = []
    for eng in a.engines.split(","):
        engine = dem_reference.get_engine(eng)
        prot = engine.comparison_protocol(base, 1.0, sc).replace(
            theta_end=thetas[-1], snapshots=thetas, history_dtheta=0.01, rate=a.factor * base.rate, rate_elastic=None)
        tols = [float(t) for t in a.liggghts_settle_tols.split(",")] if eng == "liggghts" else [prot.settle_tol]
        for tol in tols:
            run = dem_reference.load(dem_reference.run(eng, sc, prot.replace(settle_tol=tol), None,
                                                       cache_dir=a.cache, progress=False))
            d = {t: dem_fields(run, t, model.ops)["T"] - model.state(t).T for t in thetas}
            last = d[thetas[-1]]
            for t in thetas:
                T = model.state(t).T
                rows.append(dict(engine=eng, settle_tol=tol, rate_factor=a.factor, theta=t,
                                 T_rel_l2=float(np.linalg.norm(d[t]) / np.linalg.norm(T)),
                                 T_rms_diff=float(np.sqrt(np.mean(d[t] ** 2))),
                                 cosine_to_last=float(d[t] @ last / (np.linalg.norm(d[t]) * np.linalg.norm(last))),
                                 wall_seconds=run.meta.get("wall_seconds")))
                print(rows[-1], flush=True)
    write_table(a.out, "bench_dem_settled_offset.py", argv, f"scene: L = {a.L}, mu = {a.mu:g}; rate factor "
                f"{a.factor:g}", FIELDS, rows)


if __name__ == "__main__":
    main()
