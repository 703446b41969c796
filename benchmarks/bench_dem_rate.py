"""Quasi-staticity shown, not assumed: one engine on one scene at the wall rate ``make compare``
uses and at half of it, every asserted measure of the comparison with the model at both.

A rate is quasi-static for the comparison when halving it moves every asserted measure's score
(the number its tolerance is applied to: a relative difference, a Jaccard index, an angle, ...)
by less than a third of the tolerance's width. Where the model itself is chaotic, two runs that
differ in anything at all differ by its round-off spread: with ``--ensemble k`` each row also
gets the standard deviation of its score over the model against k copies of itself with the
contact lines turned at random (``comparisons.variants.DIRECTION_PERTURBATION``), and a move within two of those is reported as chaos, not rate
(column ``within_chaos``; the strict verdict is still printed). Writes ``benchmarks/results/{engine}_rate_L{L}.csv``
with one row per asserted measure (model against the run at the rate, and at half of it) plus the
wall times, and prints the verdict.

    .venv/bin/python benchmarks/bench_dem_rate.py --engine yade --L 30       # a few minutes
    .venv/bin/python benchmarks/bench_dem_rate.py --engine liggghts --L 100 --mu 0.5
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import platform
import sys
from pathlib import Path

import numpy as np

import dem_reference
from comparisons.compare import compare_sides
from comparisons.driver import SLIDING_RATE_FACTOR, engine_protocols, model_run, model_variants, snapshot_thetas
from comparisons.sides import dem_side
from linmodel import Scene

RESULTS = Path(__file__).with_name("results")
FIELDS = ["measure", "theta", "score_at_rate", "score_at_half", "movement", "width", "movement_over_width",
          "quasi_static", "ok_at_rate", "ok_at_half", "ensemble_std", "within_chaos"]


def movements(rows_rate, rows_half):
    """Per asserted measure present at both rates: (row at rate, row at half, |score change|)."""
    half = {r.measure: r for r in rows_half}
    out = []
    for r in rows_rate:
        h = half.get(r.measure)
        if r.ok is None or h is None or r.width is None:
            continue
        move = abs(r.score - h.score) if (r.score is not None and h.score is not None) else float("inf")
        out.append((r, h, move))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--engine", choices=sorted(dem_reference.ENGINES), default="yade")
    ap.add_argument("--L", type=int, default=30)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--rate-factor", type=float, default=SLIDING_RATE_FACTOR,
                    help="of the default rate where contacts slide (default: the engine's own choice)")
    ap.add_argument("--dtheta", type=float, default=1e-4, help="the model's step")
    ap.add_argument("--cache", type=Path, default=dem_reference.DEFAULT_CACHE)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--ensemble", type=int, default=0, help="perturbed model runs for the chaos column")
    ap.add_argument("--half-result", type=Path, default=None,
                    help="use this finished result for the half rate instead of running it (e.g. a run "
                         "stopped early and finished up to its last frame with dem_reference.engine.finish); "
                         "both runs are then compared up to where it ends")
    a = ap.parse_args(argv)
    scene = Scene(L=a.L, mu=a.mu)
    eng = dem_reference.get_engine(a.engine)
    snaps = snapshot_thetas(a.theta_end)
    prot = engine_protocols(scene, [eng], a.theta_end, snaps, a.rate_factor)[eng.name]
    half = prot.replace(rate=0.5 * prot.rate, rate_elastic=None if prot.rate_elastic is None else 0.5 * prot.rate_elastic)
    runs = {"rate": dem_reference.load(dem_reference.run(eng, scene, prot, cache_dir=a.cache))}
    if a.half_result is not None:
        runs["half"] = dem_reference.load(a.half_result)
        req = a.half_result / "request.json"
        got = json.loads(req.read_text())["protocol"] if req.exists() else {}
        if got and (got.get("rate") != half.rate or got.get("rate_elastic") != half.rate_elastic):
            raise SystemExit(f"{a.half_result} was not run at half the rate ({got.get('rate')} != {half.rate})")
    else:
        runs["half"] = dem_reference.load(dem_reference.run(eng, scene, half, cache_dir=a.cache))
    # compare both runs over the range both have (a --half-result may end early)
    upto = min(float(r.history()["theta"].iloc[-1]) for r in runs.values())
    snaps = [t for t in snaps if t <= upto + 1e-9]
    m_rigid = model_run(*model_variants(scene, prot.kw_for(scene))[0], upto, a.dtheta, snaps)  # the rigid walls only
    sides = {label: dem_side(run, m_rigid.ops, f"{eng.title} at {label}", eng.name) for label, run in runs.items()}
    rows_rate, _ = compare_sides(m_rigid, sides["rate"])
    rows_half, _ = compare_sides(m_rigid, sides["half"])
    moved = movements(rows_rate, rows_half)
    chaos = {}
    if a.ensemble:
        from comparisons.sides import model_side
        from comparisons.variants import DIRECTION_PERTURBATION
        from linmodel import simulate

        def members():  # the model's own spread: its contact lines turned at random (comparisons.variants)
            for k in range(1, a.ensemble + 1):
                res = simulate(scene, theta_end=upto, dtheta=a.dtheta, snapshots=[0.0] + list(snaps),
                               direction_perturbation=DIRECTION_PERTURBATION, seed=k)
                yield model_side(res, f"model, contacts turned #{k}")

        scores = {}
        for mem in members():
            for r in compare_sides(m_rigid, mem)[0]:
                if r.score is not None:
                    scores.setdefault(r.measure, []).append(r.score)
        chaos = {k: float(np.std(v, ddof=1)) for k, v in scores.items() if len(v) > 1}
    out = a.out or RESULTS / f"{eng.name}_rate_L{a.L}{'' if a.mu == 0.5 else f'_mu{a.mu:g}'}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    bad = [r.measure for r, h, mv in moved if not mv < r.width / 3]
    beyond = [r.measure for r, h, mv in moved if not (mv < r.width / 3 or mv < 2 * chaos.get(r.measure, 0.0))]
    with open(out, "w", newline="") as f:
        f.write(f"# command: python benchmarks/bench_dem_rate.py {' '.join(sys.argv[1:] if argv is None else argv)}\n"
                f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}; machine: {platform.node()}\n"
                f"# rates (rad per time unit, where contacts slide / elastic): {prot.rate:.4g} / {prot.rate_elastic} "
                f"and {half.rate:.4g} / {half.rate_elastic}\n"
                f"# wall seconds: at rate {sides['rate'].seconds:.1f}, at half {sides['half'].seconds:.1f}"
                f"{'' if upto >= a.theta_end - 1e-9 else f'; compared up to theta = {upto:g} (the half-rate run ends there)'}\n"
                f"# quasi-static (every asserted measure moves by < width/3): {not bad}"
                f"{'; not: ' + ', '.join(bad) if bad else ''}\n"
                + (f"# model round-off ensemble of {a.ensemble} members: moves beyond width/3 and beyond 2 ensemble "
                   f"std of the score: {', '.join(beyond) if beyond else 'none'}\n" if a.ensemble else ""))
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r, h, mv in moved:
            w.writerow(dict(measure=r.measure, theta=r.theta, score_at_rate=f"{r.score:.6g}",
                            score_at_half=f"{h.score:.6g}", movement=f"{mv:.4g}", width=f"{r.width:.4g}",
                            movement_over_width=f"{mv / r.width:.3f}", quasi_static=mv < r.width / 3,
                            ok_at_rate=r.ok, ok_at_half=h.ok,
                            ensemble_std=f"{chaos[r.measure]:.4g}" if r.measure in chaos else "",
                            within_chaos=(mv < 2 * chaos[r.measure]) if r.measure in chaos else ""))
    print(out.read_text())
    print(f"{eng.title} L={a.L} mu={a.mu:g}: {'quasi-static' if not bad else 'NOT quasi-static'} "
          f"({len(moved) - len(bad)}/{len(moved)} measures move by less than a third of their tolerance)")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
