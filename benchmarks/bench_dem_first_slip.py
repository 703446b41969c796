"""Which contact slips first, in the model and in each DEM engine, from a snapshot before the onset.

Before any slip every contact's N and T are linear in theta, so one snapshot at --theta (below
the onset) and the settled state give each contact's own breaking angle (eq. (14),
``linmodel.coulomb.onset_per_contact``), for the model and for each engine alike. Writes one row
per run and contact for the model's --contacts earliest contacts and the engine's earliest: both
breaking angles and the engine's N and T against the model's. Where many contacts break within a
fraction of a percent of each other (a degenerate first slip), the engine's onset is the earliest
of many noisy values, and comes out early by about the spread of its T.

    .venv/bin/python benchmarks/bench_dem_first_slip.py --L 100 --mu 0.1 --out benchmarks/results/dem_first_slip_L100_mu0.1.csv
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_dem_onset import write_table

import dem_reference
from comparisons.mapping import dem_fields, model_fields
from linmodel import Scene, simulate
from linmodel.coulomb import onset_per_contact

FIELDS = ["engine", "rate_factor", "contact", "rank_model", "onset_model", "onset_engine", "onset_engine_rel",
          "N0_model", "N0_engine", "N_model", "N_engine", "T_model", "T_engine", "T_rel_diff", "engine_first",
          "n_model_within_0.5pct", "engine_min_rel"]


def contact_onsets(f0, f1, theta, scene):
    """Each contact's breaking angle from the settled state and one elastic snapshot at theta."""
    return onset_per_contact(f0["N"], (f1["N"] - f0["N"]) / theta, f1["T"] / theta, scene.mu, scene.kt)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.1)
    ap.add_argument("--theta", type=float, default=0.4, help="the pre-onset snapshot (below the onset, 0.535 here)")
    ap.add_argument("--engines", default="yade,liggghts")
    ap.add_argument("--factors", default="1,0.5", help="rate factors against the default rate")
    ap.add_argument("--contacts", type=int, default=8, help="how many of the model's earliest contacts to list")
    ap.add_argument("--cache", type=Path, default=None, help="keep the DEM runs here (a rerun reuses them)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    sc = Scene(L=a.L, mu=a.mu)
    res = simulate(sc, theta_end=a.theta, dtheta=1e-4, snapshots=[0.0, a.theta])
    m0, m1 = model_fields(res, 0.0), model_fields(res, a.theta)
    om = contact_onsets(m0, m1, a.theta, sc)
    if not np.isclose(om.min(), res.onset_theta_exact, rtol=1e-9):
        raise SystemExit(f"--theta {a.theta} is past the model's onset {res.onset_theta_exact:.4f}")
    n_close = int((om <= om.min() * 1.005).sum())
    base = dem_reference.default_protocol(sc)
    rows = []
    for factor in (float(f) for f in a.factors.split(",")):
        prot = base.replace(theta_end=a.theta, snapshots=(a.theta,), rate=factor * base.rate, rate_elastic=None)
        for eng in a.engines.split(","):
            run = dem_reference.load(dem_reference.run(eng, sc, prot, cache_dir=a.cache, progress=False))
            d0, d1 = dem_fields(run, 0.0, res.ops), dem_fields(run, a.theta, res.ops)
            od = contact_onsets(d0, d1, a.theta, sc)
            first = int(od.argmin())
            listed = list(np.argsort(om, kind="stable")[: a.contacts])
            for k in listed + ([first] if first not in listed else []):
                rows.append(dict(
                    engine=eng, rate_factor=factor, contact=int(k), rank_model=int((om < om[k]).sum()),
                    onset_model=om[k], onset_engine=od[k], onset_engine_rel=od[k] / om[k] - 1,
                    N0_model=m0["N"][k], N0_engine=d0["N"][k], N_model=m1["N"][k], N_engine=d1["N"][k],
                    T_model=m1["T"][k], T_engine=d1["T"][k], T_rel_diff=d1["T"][k] / m1["T"][k] - 1,
                    engine_first=int(k) == first, **{"n_model_within_0.5pct": n_close},
                    engine_min_rel=od.min() / om.min() - 1))
            print(eng, factor, f"model onset {om.min():.4f} ({n_close} contacts within 0.5%), engine's earliest "
                  f"{od.min():.4f} on contact {first}", flush=True)
    write_table(a.out, "bench_dem_first_slip.py", argv, f"scene: L = {a.L}, mu = {a.mu:g}; snapshot at theta = "
                f"{a.theta:g}; N, T in the model's units at that snapshot", FIELDS, rows)


if __name__ == "__main__":
    main()
