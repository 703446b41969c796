"""Quasi-staticity shown, not assumed: one scene at the chosen wall rate and at half of it.

Reports, per snapshot theta, how much the normal and tangential contact forces, the wall
torque and the number of sliding contacts change when the rate is halved, and the onset
theta of slip at both rates against the model's exact onset. Writes
``benchmarks/results/yade_rate_L{L}.csv``.

    .venv/bin/python benchmarks/bench_yade_rate.py --L 30            # about 2 minutes
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
from linmodel import Scene, simulate

from dem_reference import Protocol, default_protocol, load, run
from dem_reference.runner import DEFAULT_CACHE

RESULTS = Path(__file__).with_name("results")


def model_onset(scene):
    """The model's exact onset (closed form, no stepping)."""
    return simulate(scene, theta_end=0.0).onset_theta_exact


def rel_l2(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b)) if np.linalg.norm(b) > 0 else float("nan")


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
    h1, h2 = r1.history(), r2.history()
    o1, o2 = r1.onset(), r2.onset()
    rows.append(dict(theta="", quantity="onset_theta", at_rate=o1, at_half=o2,
                     rel_change=(o1 - o2) / o2, model=exact,
                     note=f"model rigid {exact:.5f}; model kw={r1.kw:g} {exact_w:.5f}"))
    rows.append(dict(theta="", quantity="wall_seconds", at_rate=s1, at_half=s2, rel_change="",
                     model="", note=f"rates {p1.rate:g} and {p2.rate:g} rad/time; "
                                    f"elastic {p1.rate_elastic} and {p2.rate_elastic}"))
    for th in r1.thetas:
        c1, c2 = r1.contacts(th), r2.contacts(th)
        g1 = h1.loc[np.isclose(h1.theta, th)].iloc[0]
        g2 = h2.loc[np.isclose(h2.theta, th)].iloc[0]
        rows.append(dict(theta=th, quantity="Fn_relL2", at_rate="", at_half="",
                         rel_change=rel_l2(c1.Fn.to_numpy(), c2.Fn.to_numpy()), model="", note=""))
        rows.append(dict(theta=th, quantity="Ft_relL2", at_rate="", at_half="",
                         rel_change=rel_l2(c1.Ft.to_numpy(), c2.Ft.to_numpy()), model="", note=""))
        rows.append(dict(theta=th, quantity="torque_row", at_rate=g1.torque_row, at_half=g2.torque_row,
                         rel_change=(g1.torque_row - g2.torque_row) / g2.torque_row, model="", note=""))
        rows.append(dict(theta=th, quantity="n_sliding", at_rate=int(c1.sliding.sum()),
                         at_half=int(c2.sliding.sum()), rel_change="", model="",
                         note=f"eta sliding {int(c1.sliding[c1.dir == 'eta'].sum())} / "
                              f"{int(c2.sliding[c2.dir == 'eta'].sum())}"))
        rows.append(dict(theta=th, quantity="unbalanced", at_rate=g1.unbalanced, at_half=g2.unbalanced,
                         rel_change="", model="", note=""))
    out = a.out or RESULTS / f"yade_rate_L{a.L}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["theta", "quantity", "at_rate", "at_half", "rel_change", "model", "note"])
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    print(out.read_text())
    return out


if __name__ == "__main__":
    main()
