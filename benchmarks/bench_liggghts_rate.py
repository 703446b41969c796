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
import csv
import time
from pathlib import Path

import numpy as np
from linmodel import Scene, simulate

from dem_reference import Protocol, load
from dem_reference.liggghts_deck import LiggghtsOptions
from dem_reference.liggghts_runner import run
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
    (r1, s1, p1), (r2, s2, p2) = runs["rate"], runs["half"]
    exact_w = model_onset(Scene(L=a.L, kw=r1.kw))
    u = prot.units
    rows = []
    h1, h2 = r1.history(), r2.history()
    o1, o2 = r1.onset(), r2.onset()
    rows.append(dict(theta="", quantity="onset_theta", at_rate=o1, at_half=o2, rel_change=(o1 - o2) / o2,
                     model=exact, note=f"model rigid {exact:.5f}; model kw={r1.kw:g} {exact_w:.5f}; "
                                       f"DEM vs kw model {(o1 - exact_w) / exact_w:+.2e} / {(o2 - exact_w) / exact_w:+.2e}"))
    rows.append(dict(theta="", quantity="wall_seconds", at_rate=s1, at_half=s2, rel_change="", model="",
                     note=f"rates {r1.meta['params']['omega']:.4g} and {r2.meta['params']['omega']:.4g} rad/time "
                          f"({u.theta_per_t0(r1.meta['params']['omega']):.3g} and "
                          f"{u.theta_per_t0(r2.meta['params']['omega']):.3g} theta per sqrt(m/kn)); "
                          f"zeta {p1.zeta:g}, viscous {p1.viscous_turn:g}; np {a.np}"))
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
        s_1, s_2 = c1.sliding.to_numpy(), c2.sliding.to_numpy()
        union = (s_1 | s_2).sum()
        rows.append(dict(theta=th, quantity="n_sliding", at_rate=int(s_1.sum()), at_half=int(s_2.sum()),
                         rel_change="", model="",
                         note=f"Jaccard {((s_1 & s_2).sum() / union) if union else 1.0:.3f}"))
        rows.append(dict(theta=th, quantity="unbalanced", at_rate=g1.unbalanced, at_half=g2.unbalanced,
                         rel_change="", model="", note=""))
    out = a.out or RESULTS / f"liggghts_rate_L{a.L}.csv"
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
