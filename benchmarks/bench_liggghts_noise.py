"""LIGGGHTS's kinematic slip reconstruction against the wall rate (why compare runs it at its
default rate): before the onset nothing slips, so the reconstructed ``Psi - Psi0`` is pure error.

For L = 10 (and --L), theta 0..4, at the default rate times 1, 1/2 and 1/4, writes
``benchmarks/results/liggghts_noise_L{L}.csv``: max |dPsi| against the model at theta = 2
(pre-onset) and 4, and the relative L2 error of T, for LIGGGHTS and YADE side by side.

    .venv/bin/python benchmarks/bench_liggghts_noise.py --L 10     # about a minute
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
    a = ap.parse_args(argv)
    sc = Scene(L=a.L)
    res = simulate(sc, theta_end=4, dtheta=1e-4, snapshots=[0.0, 2.0, 4.0])
    base = dem_reference.default_protocol(sc)
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        for factor in (1.0, 0.5, 0.25):
            prot = base.replace(theta_end=4.0, snapshots=(2.0, 4.0), rate=factor * base.rate, rate_elastic=None)
            for eng in ("liggghts", "yade"):
                run = dem_reference.load(dem_reference.run(eng, sc, prot, cache_dir=cache, progress=False))
                row = dict(engine=eng, rate_factor=factor, rate=prot.rate, seconds=run.meta.get("wall_seconds"))
                for th in (2.0, 4.0):
                    f, m = dem_fields(run, th, res.ops), model_fields(res, th)
                    row[f"max_dPsi_err_theta{th:g}"] = float(np.abs(f["dPsi"] - m["dPsi"]).max())
                    row[f"T_relL2_theta{th:g}"] = float(np.linalg.norm(f["T"] - m["T"]) / np.linalg.norm(m["T"]))
                rows.append(row)
                print(row, flush=True)
    out = RESULTS / f"liggghts_noise_L{a.L}.csv"
    out.parent.mkdir(exist_ok=True)
    with open(out, "w", newline="") as fh:
        fh.write(f"# command: python benchmarks/bench_liggghts_noise.py --L {a.L}\n"
                 f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}\n")
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
