"""Quasi-staticity of the LIGGGHTS scenes shown, not assumed: one scene at the chosen wall
rate and at half of it (the same damping), as ``bench_yade_rate.py`` does for YADE.

Reports, per snapshot theta, how much the normal and tangential contact forces, the wall
torque and the number of sliding contacts change when the rate is halved, and the onset of
slip at both rates against the model's exact onset (rigid walls, and elastic walls as stiff
as the DEM's). Writes ``benchmarks/results/liggghts_rate_L{L}.csv``.

    .venv/bin/python benchmarks/bench_liggghts_rate.py --L 30      # about 1.5 minutes
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from linmodel import Scene

from dem_reference import Protocol, load
from dem_reference.liggghts_deck import LiggghtsOptions
from dem_reference.liggghts_runner import run
from dem_reference.runner import DEFAULT_CACHE

from rate_common import RESULTS, model_onset, snapshot_rows, write_rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--L", type=int, default=30)
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=Protocol().rate, help="chosen rate, rad per time unit")
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    scene = Scene(L=a.L)
    snaps = tuple(t for t in Protocol().snapshots if t <= a.theta_end)
    prot = Protocol(theta_end=a.theta_end, snapshots=snaps)
    runs = {}
    for label, factor in (("rate", 1.0), ("half", 0.5)):
        opts = LiggghtsOptions(rate=a.rate * factor)
        t = time.time()
        r = load(run(scene, prot, a.cache, np=a.np, options=opts))
        runs[label] = (r, r.meta.get("wall_seconds", time.time() - t), opts)
    exact = model_onset(scene)
    (r1, s1, p1), (r2, s2, _) = runs["rate"], runs["half"]
    exact_w = model_onset(Scene(L=a.L, kw=r1.kw))
    u = prot.units
    rows = []
    o1, o2 = r1.onset(), r2.onset()
    rows.append(dict(theta="", quantity="onset_theta", at_rate=o1, at_half=o2, rel_change=(o1 - o2) / o2,
                     model=exact, note=f"model rigid {exact:.5f}; model kw={r1.kw:g} {exact_w:.5f}; "
                                       f"DEM vs kw model {(o1 - exact_w) / exact_w:+.2e} / {(o2 - exact_w) / exact_w:+.2e}"))
    rows.append(dict(theta="", quantity="wall_seconds", at_rate=s1, at_half=s2, rel_change="", model="",
                     note=f"rates {r1.meta['params']['omega']:.4g} and {r2.meta['params']['omega']:.4g} rad/time "
                          f"({u.theta_per_t0(r1.meta['params']['omega']):.3g} and "
                          f"{u.theta_per_t0(r2.meta['params']['omega']):.3g} theta per sqrt(m/kn)); "
                          f"zeta {p1.zeta:g}, viscous {p1.viscous_turn:g}; np {a.np}"))

    def jaccard(c1, c2):
        s_1, s_2 = c1.sliding.to_numpy(), c2.sliding.to_numpy()
        union = (s_1 | s_2).sum()
        return f"Jaccard {((s_1 & s_2).sum() / union) if union else 1.0:.3f}"

    rows += snapshot_rows(r1, r2, jaccard)
    out = a.out or RESULTS / f"liggghts_rate_L{a.L}.csv"
    return write_rows(rows, out)


if __name__ == "__main__":
    main()
