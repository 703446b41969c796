"""Where each DEM engine reaches its first Coulomb limit, resolved finely: is a difference of
onsets the history's resolution or the engines themselves?

Runs each engine on the scene from theta = 0 to --theta-end (past the onset) with a history
row every theta of --spacings (the comparison's and a finer one), at the default rate times each
of --factors (and, for YADE, each elastic-phase local damping of --yade-damping-elastic; for
LIGGGHTS each dither of --liggghts-dither), each
engine's comparison protocol otherwise (YADE settles to its tolerance for the scene's L), and
writes one row per run: the onset from its history, the onset from the same history thinned to
the comparison's spacing (--coarse), the model's onset, each relative to the model's, and how far
the largest Coulomb ratio falls back between consecutive rows before the onset (a quasi-static,
linear state never falls back: this is the size of the packing's motion about the driven path). None of these
changes should move a quasi-static onset: the spread of an engine's rows is how well that
engine determines the onset at this scene.

    .venv/bin/python benchmarks/bench_dem_onset.py --L 100 --mu 0.1 --out benchmarks/results/dem_rate_ladder_L100_mu0.1.csv
"""
from __future__ import annotations

import argparse
import csv
import datetime
import shlex
import sys
from pathlib import Path

import numpy as np

import dem_reference
from comparisons.mapping import dem_fields
from linmodel import Scene, simulate
from linmodel.coulomb import first_slip_row, onset_from_ratio_history

FIELDS = ["engine", "rate_factor", "rate", "yade_damping_elastic", "liggghts_dither", "history_dtheta", "onset_fine", "onset_coarse",
          "onset_model", "fine_rel", "coarse_rel", "robust_onset", "robust_onset_model", "robust_rel",
          "row_T_rel_l2", "row_T_max_rel", "largest_fallback", "wall_seconds"]


def write_table(path: Path, script: str, argv, about: str, fields, rows):
    """The benchmark's CSV: the command that made it, the date and what it is about, then the rows."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        f.write(f"# command: python benchmarks/{script} {shlex.join(sys.argv[1:] if argv is None else argv)}\n"
                f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}; {about}\n")
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def thinned(theta, ratio, spacing):
    """The rows of a history that fall on multiples of ``spacing``."""
    k = np.flatnonzero(np.abs(theta / spacing - np.round(theta / spacing)) < 1e-6)
    return theta[k], ratio[k]


def largest_fallback(ratio, onset_index):
    """The largest drop of the ratio from one row to the next before the onset."""
    d = np.diff(ratio[: max(onset_index, 1)])
    return float(max(0.0, -d.min())) if d.size else 0.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.1)
    ap.add_argument("--theta-end", type=float, default=0.7, help="a little past the onset (0.535 at L = 100, mu = 0.1)")
    ap.add_argument("--spacings", default="0.002", help="history spacings of these runs")
    ap.add_argument("--coarse", type=float, default=None, help="the comparison's spacing (default: the protocol's)")
    ap.add_argument("--engines", default="yade,liggghts")
    ap.add_argument("--factors", default="1,0.5,0.25,0.125", help="rate factors against the default rate")
    ap.add_argument("--yade-damping-elastic", default="", help="comma-separated local dampings (default: YADE's own)")
    ap.add_argument("--liggghts-dither", default="", help="comma-separated dithers, ulps (default: LIGGGHTS' own)")
    ap.add_argument("--snapshot", type=float, default=0.4,
                    help="a theta before the onset: T of the first slip's row against the model's there")
    ap.add_argument("--cache", type=Path, default=None, help="keep the DEM runs here (a rerun reuses them)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    sc = Scene(L=a.L, mu=a.mu)
    base = dem_reference.default_protocol(sc)
    coarse = a.coarse or base.history_dtheta
    model = simulate(sc, theta_end=a.theta_end, dtheta=1e-4, snapshots=[0.0, a.snapshot])
    onset_model = float(model.onset_theta_exact)
    robust_model = model.summary["onset_theta_robust"]
    lat = model.ops.lat
    c0 = lat.contact_id(model.summary["onset_contact"]["i"], model.summary["onset_contact"]["j"],
                        model.summary["onset_contact"]["dir"])
    row_mask = first_slip_row(lat, c0)
    T_model = model.state(a.snapshot).T[row_mask]
    big = np.abs(T_model) > 1e-3 * np.abs(T_model).max()  # contacts with a T to be off by (not the corner's)
    # the option each engine's runs are repeated over: (its name, the values; None: the default)
    varied = {"yade": ("damping_elastic", a.yade_damping_elastic), "liggghts": ("dither", a.liggghts_dither)}
    varied = {e: (name, [float(x) for x in v.split(",") if x.strip()] or [None]) for e, (name, v) in varied.items()}
    rows = []
    plans = [(float(f), float(h)) for f in a.factors.split(",") for h in a.spacings.split(",")]
    for factor, spacing in plans:
        for eng in a.engines.split(","):
            engine = dem_reference.get_engine(eng)
            # each engine's comparison protocol (YADE's settling tolerance at this L among it), at
            # one rate throughout: the ladder's factor times the default
            prot = engine.comparison_protocol(base, 1.0, sc).replace(
                theta_end=a.theta_end, snapshots=(a.snapshot,), history_dtheta=spacing,
                rate=factor * base.rate, rate_elastic=None)
            name, values = varied[eng]
            for value in values:
                options = engine.make_options(**{name: value}) if value is not None else None
                run = dem_reference.load(dem_reference.run(eng, sc, prot, options, cache_dir=a.cache, progress=False))
                h = run.history()
                th, r = h["theta"].to_numpy(float), h["max_ratio"].to_numpy(float)
                fine = onset_from_ratio_history(th, r)
                coarse_onset = onset_from_ratio_history(*thinned(th, r, coarse))
                hit = np.flatnonzero(th >= (fine if fine is not None else np.inf))
                T_dem = dem_fields(run, a.snapshot, model.ops)["T"][row_mask]
                robust = run.robust_onset()
                row = dict(engine=eng, rate_factor=factor, rate=prot.rate,
                           yade_damping_elastic=value if eng == "yade" and value is not None else "",
                           liggghts_dither=value if eng == "liggghts" and value is not None else "",
                           history_dtheta=spacing, onset_fine=fine, onset_coarse=coarse_onset, onset_model=onset_model,
                           fine_rel=None if fine is None else fine / onset_model - 1,
                           coarse_rel=None if coarse_onset is None else coarse_onset / onset_model - 1,
                           robust_onset=robust, robust_onset_model=robust_model,
                           robust_rel=None if robust is None or robust_model is None else robust / robust_model - 1,
                           row_T_rel_l2=float(np.linalg.norm(T_dem - T_model) / np.linalg.norm(T_model)),
                           row_T_max_rel=float(np.max(np.abs(T_dem[big] / T_model[big] - 1))),
                           largest_fallback=largest_fallback(r, hit[0] if hit.size else len(r)),
                           wall_seconds=run.meta.get("wall_seconds"))
                rows.append(row)
                print(row, flush=True)
    write_table(a.out, "bench_dem_onset.py", argv, f"scene: L = {a.L}, mu = {a.mu:g}; coarse spacing {coarse:g} "
                "(the comparison's)", FIELDS, rows)


if __name__ == "__main__":
    main()
