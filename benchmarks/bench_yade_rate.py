"""Quasi-staticity shown, not assumed: one scene at the chosen wall rate and at half of it.

Reports, per snapshot theta, how much the normal and tangential contact forces, the wall
torque and the number of sliding contacts change when the rate is halved, and the onset
theta of slip at both rates against the model's exact onset. Writes
``benchmarks/results/yade_rate_L{L}.csv``.

    .venv/bin/python benchmarks/bench_yade_rate.py --L 30            # about 2 minutes
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from linmodel import Scene

from dem_reference import Protocol, default_protocol, load, run
from dem_reference.runner import DEFAULT_CACHE

from rate_common import RESULTS, model_onset, snapshot_rows, write_rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--L", type=int, default=30)
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=Protocol().rate, help="chosen rate, rad per time unit")
    ap.add_argument("--rate-elastic", type=float, default=Protocol().rate_elastic)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    scene = Scene(L=a.L)
    snaps = tuple(t for t in Protocol().snapshots if t <= a.theta_end)
    runs = {}
    for label, factor in (("rate", 1.0), ("half", 0.5)):
        prot = default_protocol(scene, rate=a.rate * factor, theta_end=a.theta_end, snapshots=snaps,
                        rate_elastic=None if a.rate_elastic is None else a.rate_elastic * factor)
        t = time.time()
        path = run(scene, prot, a.cache)
        r = load(path)
        runs[label] = (r, r.meta.get("wall_seconds", time.time() - t), prot)
    exact = model_onset(scene)
    exact_w = model_onset(Scene(L=a.L, kw=runs["rate"][0].kw))
    (r1, s1, p1), (r2, s2, p2) = runs["rate"], runs["half"]
    rows = []
    o1, o2 = r1.onset(), r2.onset()
    rows.append(dict(theta="", quantity="onset_theta", at_rate=o1, at_half=o2,
                     rel_change=(o1 - o2) / o2, model=exact,
                     note=f"model rigid {exact:.5f}; model kw={r1.kw:g} {exact_w:.5f}"))
    rows.append(dict(theta="", quantity="wall_seconds", at_rate=s1, at_half=s2, rel_change="",
                     model="", note=f"rates {p1.rate:g} and {p2.rate:g} rad/time; "
                                    f"elastic {p1.rate_elastic} and {p2.rate_elastic}"))
    rows += snapshot_rows(r1, r2, lambda c1, c2: f"eta sliding {int(c1.sliding[c1.dir == 'eta'].sum())} / "
                                                 f"{int(c2.sliding[c2.dir == 'eta'].sum())}")
    out = a.out or RESULTS / f"yade_rate_L{a.L}.csv"
    return write_rows(rows, out)


if __name__ == "__main__":
    main()
