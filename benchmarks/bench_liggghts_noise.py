"""LIGGGHTS's kinematic slip reconstruction against the wall rate (why compare runs it at its
default rate): before the onset nothing slips, so the reconstructed ``Psi - Psi0`` is pure error.

For L = 10 (and --L), theta 0..4 (--theta-end), at the default rate times 1, 1/2 and 1/4
(--factors), writes ``benchmarks/results/liggghts_noise_L{L}.csv``: max |dPsi| against the model
at each snapshot and the relative L2 error of T, for LIGGGHTS and YADE side by side; and, to tell
a rate lag from other errors, the size of T's difference to the model (``T_diff_norm``) and how
much of it was already there one snapshot earlier (``T_diff_corr_prev``: a steady lag behind a
wall turning at a constant rate is the same field at every angle, and halves with the rate); the
lead or lag of the DEM's T against the model's (``T_lead``, in theta) and what no such shift
explains (``T_shape_relL2``); and a row LIGGGHTS against YADE, the report's engine pair, with the
cosine between the two engines' differences to the model (1: the same error, 0: independent).

    .venv/bin/python benchmarks/bench_liggghts_noise.py --L 10     # about a minute
    .venv/bin/python benchmarks/bench_liggghts_noise.py --L 100 --theta-end 2 --factors 1,0.5
"""
from __future__ import annotations

import argparse
import csv
import datetime
import tempfile
from pathlib import Path

import numpy as np

import dem_reference
from comparisons.mapping import dem_fields, model_fields
from comparisons.measures import relative_l2
from linmodel import Scene, simulate

RESULTS = Path(__file__).with_name("results")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--L", type=int, default=10)
    ap.add_argument("--theta-end", type=float, default=4.0, help="before the onset (about 2.4 at mu = 0.5)")
    ap.add_argument("--factors", default="1,0.5,0.25", help="rate factors against the default rate")
    ap.add_argument("--yade-damping-elastic", default="",
                    help="comma-separated local dampings of YADE in the elastic phase (default: YADE's own)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="keep the DEM runs in this cache (a rerun reuses them); default: a temporary one")
    ap.add_argument("--out", type=Path, default=None, help="default: results/liggghts_noise_L{L}.csv")
    a = ap.parse_args(argv)
    dampings = [float(x) for x in a.yade_damping_elastic.split(",") if x.strip()] or [None]
    factors = [float(f) for f in a.factors.split(",")]
    sc = Scene(L=a.L)
    thetas = (a.theta_end / 2, a.theta_end)
    res = simulate(sc, theta_end=a.theta_end, dtheta=1e-4, snapshots=[0.0, *thetas])
    base = dem_reference.default_protocol(sc)
    model = {th: model_fields(res, th) for th in thetas}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cache = a.cache or tmp
        for factor in factors:
            prot = base.replace(theta_end=a.theta_end, snapshots=thetas, rate=factor * base.rate, rate_elastic=None)
            T_of = {}
            sides = [("liggghts", None)] + [("yade", d) for d in dampings]
            for eng, damping in sides:
                opts = None if damping is None else dem_reference.get_engine(eng).make_options(damping_elastic=damping)
                run = dem_reference.load(dem_reference.run(eng, sc, prot, opts, cache_dir=cache, progress=False))
                row = dict(engine=eng, rate_factor=factor, rate=prot.rate, seconds=run.meta.get("wall_seconds"),
                           yade_damping_elastic="" if damping is None else damping)
                prev = None
                for th in thetas:
                    f, m = dem_fields(run, th, res.ops), model[th]
                    T_of[eng, damping, th] = f["T"]
                    d = f["T"] - m["T"]
                    row[f"max_dPsi_err_theta{th:g}"] = float(np.abs(f["dPsi"] - m["dPsi"]).max())
                    row[f"T_relL2_theta{th:g}"] = relative_l2(f["T"], m["T"])
                    row[f"T_diff_norm_theta{th:g}"] = float(np.linalg.norm(d))
                    if prev is not None:
                        row[f"T_diff_corr_prev_theta{th:g}"] = float(np.corrcoef(prev, d)[0, 1])
                    prev = d
                    # Before the onset the model's T grows in proportion to theta, so the part of
                    # the DEM's T along the model's is the model at a shifted angle: the DEM leads
                    # (> 0) or lags the wall by T_lead; T_shape is what no shift explains.
                    c = float(f["T"] @ m["T"] / (m["T"] @ m["T"]))
                    row[f"T_lead_theta{th:g}"] = (c - 1.0) * th
                    row[f"T_shape_relL2_theta{th:g}"] = relative_l2(f["T"], c * m["T"])
                rows.append(row)
                print(row, flush=True)
            # the report's engine-against-engine row: LIGGGHTS against YADE as the reference
            for damping in dampings:
                row = dict(engine="liggghts vs yade", rate_factor=factor, rate=prot.rate,
                           yade_damping_elastic="" if damping is None else damping)
                for th in thetas:
                    row[f"T_relL2_theta{th:g}"] = relative_l2(T_of["liggghts", None, th], T_of["yade", damping, th])
                    dy, dl = (T_of[e, dd, th] - model[th]["T"] for e, dd in (("yade", damping), ("liggghts", None)))
                    row[f"T_diff_cosine_theta{th:g}"] = float(dy @ dl / (np.linalg.norm(dy) * np.linalg.norm(dl)))
                rows.append(row)
                print(row, flush=True)
    out = a.out or RESULTS / f"liggghts_noise_L{a.L}.csv"
    out.parent.mkdir(exist_ok=True)
    with open(out, "w", newline="") as fh:
        fh.write(f"# command: python benchmarks/bench_liggghts_noise.py --L {a.L} --theta-end {a.theta_end:g}"
                 f" --factors {a.factors}" + (f" --yade-damping-elastic {a.yade_damping_elastic}" if a.yade_damping_elastic else "")
                 + (f" --out {a.out}" if a.out else "") + "\n"
                 f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}\n")
        fields = list(dict.fromkeys(k for r in rows for k in r))
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
