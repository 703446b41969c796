"""What a DEM comparison run costs, per unit theta, against the scene size L.

Each engine runs the protocol ``make compare`` gives it (``engine.comparison_protocol``) on the
default scene at L = 10, 30, 100 to theta = 20, one run at a time (cached runs of the same request
are reused: their meta keeps the times they took). Per run: settling seconds, turning seconds per
unit theta, iterations per unit theta (the protocol's rates and holds) and seconds per iteration
(the engine's speed, which grows as the number of disks L (L + 1) / 2), and the growth exponent
of the cost per theta between successive sizes. Writes a CSV with the command, machine and load.

    .venv/bin/python benchmarks/bench_dem_cost.py --out benchmarks/results/dem_cost.csv
"""
from __future__ import annotations

import argparse
import csv
import datetime
import math
import os
import platform
import sys
from pathlib import Path

import dem_reference
from comparisons.driver import SLIDING_RATE_FACTOR, engine_protocols, snapshot_thetas
from linmodel import Scene

FIELDS = ["engine", "L", "disks", "theta_end", "settle_seconds", "turn_seconds", "seconds_per_theta",
          "iterations_per_theta", "ms_per_iteration", "us_per_iteration_per_disk", "held_share", "growth_exponent",
          "total_seconds", "cached", "path"]


def one(eng, L, theta_end, rate_factor, cache):
    scene = Scene(L=L)
    prot = engine_protocols(scene, [eng], theta_end, snapshot_thetas(theta_end), rate_factor)[eng.name]
    cached = dem_reference.engine.cached_result(eng, scene, prot, None, cache) is not None
    path = dem_reference.run(eng, scene, prot, cache_dir=cache, progress=False)
    m = dem_reference.load(path).meta
    it = m["rotation_iterations"]
    turn = m["rotation_seconds"]
    return dict(engine=eng.name, L=L, disks=scene.n_sites, theta_end=theta_end,
                settle_seconds=round(m["settle_seconds"], 1), turn_seconds=round(turn, 1),
                seconds_per_theta=round(turn / theta_end, 2), iterations_per_theta=round(it / theta_end),
                ms_per_iteration=round(1e3 * turn / it, 4),
                us_per_iteration_per_disk=round(1e6 * turn / it / scene.n_sites, 4),
                held_share=round(m.get("iterations_held", 0) / it, 3) if it else 0.0,
                total_seconds=round(m["total_seconds"], 1), cached=cached, path=str(path))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--engines", default="all", help="'all' or a comma-separated list")
    ap.add_argument("--sizes", default="10,30,100")
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--rate-factor", type=float, default=SLIDING_RATE_FACTOR)
    ap.add_argument("--cache", type=Path, default=Path(".cache/dem"))
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "dem_cost.csv")
    a = ap.parse_args(argv)
    names = list(dem_reference.ENGINES) if a.engines == "all" else a.engines.split(",")
    sizes = [int(x) for x in a.sizes.split(",")]
    rows = []
    load0 = os.getloadavg()
    for name in names:
        eng = dem_reference.get_engine(name)
        prev = None
        for L in sizes:
            r = one(eng, L, a.theta_end, a.rate_factor, a.cache.resolve())
            r["growth_exponent"] = (round(math.log(r["seconds_per_theta"] / prev["seconds_per_theta"])
                                          / math.log(L / prev["L"]), 2) if prev else "")
            rows.append(r)
            prev = r
            print(r, flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with open(a.out, "w", newline="") as f:
        f.write(f"# command: python benchmarks/bench_dem_cost.py {' '.join(sys.argv[1:] if argv is None else argv)}\n"
                f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}; machine: {platform.node()}, "
                f"{os.cpu_count()} cores; load average at start {load0[0]:.1f} (a shared machine inflates the "
                "seconds, not the iterations)\n"
                "# seconds are wall times of one engine process on one core as they ran (cached runs: when they "
                "ran); growth_exponent: d log(seconds_per_theta) / d log L from the previous size\n")
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print(a.out.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
