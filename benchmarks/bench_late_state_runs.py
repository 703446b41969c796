"""How far apart the late slipped sets of equivalent runs lie: every pair of the runs given, and the model.

A comparison's E of a slipped set is one distance between two runs; whether a reference run is
a typical member of its side shows only against its side's other runs. This reads finished DEM
runs (a cache folder each, named with ``--run LABEL=PATH``: variants of one protocol, or runs of
other drivings of the wall) and the model's rigid-wall run of the same scene, and writes, at
each ``--theta``, the Jaccard distance of the slipped sets (``comparisons.measures.slipped_set``,
the comparison's own) for every pair of runs. No DEM runs are started.

    .venv/bin/python benchmarks/bench_late_state_runs.py --L 30 --mu 0.5 --theta 12 14 16 \\
        --run "YADE, short landing=CACHE/yade-L30-..." ... --out benchmarks/results/late_state_runs_L30.csv
"""
from __future__ import annotations

import argparse
import itertools
from pathlib import Path

from bench_dem_onset import write_table

import dem_reference
from comparisons import measures as M
from comparisons.sides import dem_side, model_side
from linmodel import Scene, simulate

FIELDS = ["theta", "run_a", "run_b", "jaccard_distance", "slipped_a", "slipped_b"]
MODEL = "model, rigid walls"


def labelled(spec: str) -> tuple[str, Path]:
    label, sep, path = spec.rpartition("=")
    if not sep or not label:
        raise argparse.ArgumentTypeError(f"--run takes LABEL=PATH, got {spec!r}")
    return label, Path(path)


def distances(sides: dict, thetas) -> list[dict]:
    """Every pair's Jaccard distance of the slipped sets at each theta (``sides``: label -> Side)."""
    rows = []
    for t in thetas:
        sets = {k: M.slipped_set(s.at(t)["dPsi"], s.scene) for k, s in sides.items()}
        for a, b in itertools.combinations(sets, 2):
            rows.append(dict(theta=t, run_a=a, run_b=b, jaccard_distance=1.0 - M.jaccard(sets[a], sets[b]),
                             slipped_a=int(sets[a].sum()), slipped_b=int(sets[b].sum())))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=30)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--theta", type=float, nargs="+", default=[12.0, 14.0, 16.0])
    ap.add_argument("--run", type=labelled, action="append", required=True, help="LABEL=PATH of a finished DEM run")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    sc = Scene(L=a.L, mu=a.mu)
    theta_end = max(a.theta)
    res = simulate(sc, theta_end=theta_end, dtheta=1e-4, snapshots=[0.0] + sorted(a.theta))
    sides = {MODEL: model_side(res, MODEL)}
    for label, path in a.run:
        run = dem_reference.load(path)
        if (run.scene.L, run.scene.mu) != (sc.L, sc.mu):
            raise SystemExit(f"{path} is a run of L = {run.scene.L}, mu = {run.scene.mu:g}, not of --L/--mu")
        missing = [t for t in a.theta if not any(abs(t - x) < 1e-9 for x in run.thetas)]
        if missing:
            raise SystemExit(f"{path} has no snapshot at theta {missing}")
        sides[label] = dem_side(run, res.ops, label, run.meta.get("engine", ""))
    write_table(a.out, "bench_late_state_runs.py", argv, f"scene: L = {a.L}, mu = {a.mu:g}; Jaccard distance of "
                "the slipped sets of every pair of runs", FIELDS, distances(sides, a.theta))


if __name__ == "__main__":
    main()
