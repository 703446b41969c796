"""LIGGGHTS's kinematic slip reconstruction against the wall rate (why compare runs it at its
default rate): before the onset nothing slips, so the reconstructed ``Psi - Psi0`` is pure error.

For L = 10 (and --L), theta 0..4 (--theta-end), at the default rate times 1, 1/2 and 1/4
(--factors), writes ``benchmarks/results/liggghts_noise_L{L}.csv``: max |dPsi| against the model
at each snapshot and the relative L2 error of T, for LIGGGHTS and YADE side by side; and, to tell
a rate lag from other errors, the size of T's difference to the model (``T_diff_norm``) and how
much of it was already there one snapshot earlier (``T_diff_corr_prev``: a steady lag behind a
wall turning at a constant rate is the same field at every angle, and halves with the rate).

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
from linmodel import Scene, simulate

RESULTS = Path(__file__).with_name("results")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--L", type=int, default=10)
    ap.add_argument("--theta-end", type=float, default=4.0, help="before the onset (about 2.4 at mu = 0.5)")
    ap.add_argument("--factors", default="1,0.5,0.25", help="rate factors against the default rate")
    a = ap.parse_args(argv)
    factors = [float(f) for f in a.factors.split(",")]
    sc = Scene(L=a.L)
    thetas = (a.theta_end / 2, a.theta_end)
    res = simulate(sc, theta_end=a.theta_end, dtheta=1e-4, snapshots=[0.0, *thetas])
    base = dem_reference.default_protocol(sc)
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        for factor in factors:
            prot = base.replace(theta_end=a.theta_end, snapshots=thetas, rate=factor * base.rate, rate_elastic=None)
            for eng in ("liggghts", "yade"):
                run = dem_reference.load(dem_reference.run(eng, sc, prot, cache_dir=cache, progress=False))
                row = dict(engine=eng, rate_factor=factor, rate=prot.rate, seconds=run.meta.get("wall_seconds"))
                prev = None
                for th in thetas:
                    f, m = dem_fields(run, th, res.ops), model_fields(res, th)
                    d = f["T"] - m["T"]
                    row[f"max_dPsi_err_theta{th:g}"] = float(np.abs(f["dPsi"] - m["dPsi"]).max())
                    row[f"T_relL2_theta{th:g}"] = float(np.linalg.norm(d) / np.linalg.norm(m["T"]))
                    row[f"T_diff_norm_theta{th:g}"] = float(np.linalg.norm(d))
                    if prev is not None:
                        row[f"T_diff_corr_prev_theta{th:g}"] = float(np.corrcoef(prev, d)[0, 1])
                    prev = d
                rows.append(row)
                print(row, flush=True)
    out = RESULTS / f"liggghts_noise_L{a.L}.csv"
    out.parent.mkdir(exist_ok=True)
    with open(out, "w", newline="") as fh:
        fh.write(f"# command: python benchmarks/bench_liggghts_noise.py --L {a.L} --theta-end {a.theta_end:g}"
                 f" --factors {a.factors}\n"
                 f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}\n")
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
