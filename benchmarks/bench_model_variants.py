"""How far the model's physically equivalent variants move each measure the comparison asserts,
and how large a perturbation must be to reach the competition of the zones.

For one scene: the compared sides and the variants of ``comparisons.variants`` (walls as stiff as
the DEM's and ten times stiffer, half the step, contacts turned at random), plus a ladder of
turn amplitudes. Every asserted measure of a comparison of each run against the rigid-wall run
(``comparisons.compare``: onset, robust onset, total slip, torque, Jaccard distance, zone angles)
is written per run; the last rows give each measure's standard deviation over the default
variant set as a comparison computes it (``u`` in the ``value`` column, the measure's target in
the next), the model's uncertainty in a comparison.

    python benchmarks/bench_model_variants.py --L 30 --mu 0.1 --out benchmarks/results/model_variants_L30_mu0.1.csv
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comparisons import variants as V  # noqa: E402
from comparisons.compare import compare_sides  # noqa: E402
from comparisons.driver import snapshot_thetas  # noqa: E402
from linmodel import Scene  # noqa: E402
from linmodel.infra import limit_threads  # noqa: E402

FIELDS = ["scene", "run", "default_variant", "measure", "theta", "value", "E_against_rigid", "seconds"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--L", type=int, default=30)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--dtheta", type=float, default=1e-4)
    ap.add_argument("--kw", type=float, default=100.0, help="the DEM's wall stiffness (k_n)")
    ap.add_argument("--ladder", default="1e-9,1e-6,1e-4", help="turn amplitudes beyond the default variants")
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "dem")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    scene = Scene(L=a.L, mu=a.mu)
    snaps = snapshot_thetas(a.theta_end)
    runs = V.model_runs(scene, a.kw, a.dtheta)
    default = {r.label for r in runs}
    runs += [V.ModelRun(f"model, rigid walls, contacts turned by {float(e):g} xi, seed 1", runs[0].scene, a.dtheta,
                        float(e), 1) for e in a.ladder.split(",") if float(e) != V.DIRECTION_PERTURBATION]
    rows = []
    with limit_threads(1):
        sides = []
        for r in runs:
            t0 = time.perf_counter()
            sides.append(V.model_sides([r], a.theta_end, snaps, a.cache)[0])
            sides[-1].info["seconds"] = time.perf_counter() - t0
        ref = sides[0]
        for r, s in zip(runs, sides):
            cmp, _ = compare_sides(ref, s)
            for row in cmp:
                if row.asserted:
                    rows.append(dict(scene=f"L={a.L} mu={a.mu:g}", run=r.label, default_variant=r.label in default,
                                     measure=row.measure, theta=row.theta, value=row.b, E_against_rigid=row.diff,
                                     seconds=f"{s.info['seconds']:.1f}"))
        # the model's uncertainty as a comparison computes it: the rigid-wall side with the default
        # variants, against itself
        with_variants = dataclasses.replace(ref, variants=[s for r, s in zip(runs, sides)
                                                           if r.label in default and s is not ref], _cache={})
        for row in compare_sides(with_variants, ref)[0]:
            if row.asserted:
                rows.append(dict(scene=f"L={a.L} mu={a.mu:g}", run="u of the model (the default variants)",
                                 default_variant="", measure=row.measure, theta=row.theta, value=row.u_a,
                                 E_against_rigid=row.target, seconds=""))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with open(a.out, "w", newline="") as fh:
        fh.write(f"# python benchmarks/bench_model_variants.py --L {a.L} --mu {a.mu:g} --theta-end {a.theta_end:g} "
                 f"--dtheta {a.dtheta:g} --kw {a.kw:g} --ladder {a.ladder} --out {a.out}\n")
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
