"""How far a DEM run's late measures move when only its early history changes: two finished
results of one engine on one scene (for example two protocols that differ only before the
onset), every asserted measure of the comparison with the model for both.

Where the measures of competing shear zones are chaotic, a change confined to the elastic phase
moves them as much as a change of the rate where contacts slide; this says how much, measure by
measure, as a fraction of each tolerance's width (the rate benchmark's yardstick: a third of it).
Writes a CSV with the command, both runs' protocols and one row per asserted measure.

    .venv/bin/python benchmarks/bench_dem_sensitivity.py RESULT_A RESULT_B --out benchmarks/results/yade_elastic_rate_L100.csv
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import sys
from pathlib import Path

from bench_dem_rate import movements

import dem_reference
from comparisons.compare import compare_sides
from comparisons.driver import model_run, model_variants, snapshot_thetas
from comparisons.sides import dem_side

FIELDS = ["measure", "theta", "score_a", "score_b", "movement", "width", "movement_over_width",
          "below_third", "ok_a", "ok_b"]
PROTOCOL_KEYS = ("rate", "rate_elastic", "elastic_ratio", "rate_fast", "relax_unbalanced", "settle_start")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path, help="a finished DEM result folder")
    ap.add_argument("b", type=Path, help="another, of the same engine and scene")
    ap.add_argument("--dtheta", type=float, default=1e-4, help="the model's step")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    runs = [dem_reference.load(p) for p in (args.a, args.b)]
    if runs[0].scene != runs[1].scene or runs[0].meta.get("engine") != runs[1].meta.get("engine"):
        raise SystemExit("the two results are not of the same engine and scene")
    scene = runs[0].scene
    engine = dem_reference.get_engine(runs[0].meta.get("engine", "yade"))
    upto = min(float(r.history()["theta"].iloc[-1]) for r in runs)
    snaps = snapshot_thetas(upto)
    m_rigid = model_run(*model_variants(scene, runs[0].kw)[0], upto, args.dtheta, snaps)  # the rigid walls only
    rows = [compare_sides(m_rigid, dem_side(r, m_rigid.ops, f"{engine.title} {k}", engine.name))[0]
            for k, r in zip("ab", runs)]
    moved = movements(*rows)
    big = [r.measure for r, _, mv in moved if not mv < r.width / 3]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        f.write(f"# command: python benchmarks/bench_dem_sensitivity.py {' '.join(sys.argv[1:] if argv is None else argv)}\n"
                f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}; scene: L = {scene.L}, mu = {scene.mu:g}\n")
        for k, r, path in zip("ab", runs, (args.a, args.b)):
            req = path / "request.json"
            prot = json.loads(req.read_text())["protocol"] if req.exists() else {}
            f.write(f"# {k}: {engine.title}, " + ", ".join(f"{p} = {prot.get(p)}" for p in PROTOCOL_KEYS)
                    + f"; wall seconds {r.meta.get('wall_seconds', float('nan')):.0f}\n")
        f.write(f"# measures moving by a third of their tolerance or more: {', '.join(big) if big else 'none'}\n")
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r, h, mv in moved:
            w.writerow(dict(measure=r.measure, theta=r.theta, score_a=f"{r.score:.6g}", score_b=f"{h.score:.6g}",
                            movement=f"{mv:.4g}", width=f"{r.width:.4g}", movement_over_width=f"{mv / r.width:.3f}",
                            below_third=mv < r.width / 3, ok_a=r.ok, ok_b=h.ok))
    print(args.out.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
