"""Does YADE's onset depend on how often the history is written? It should not: the rows are
readings of a quasi-static state. YADE's wall lands on every history row (and snapshot), so the
way it lands is part of the driving.

Runs YADE on Fig. 4's scene (L = 100, mu = 0.1, theta 0 to --theta-end) with its comparison
protocol at the default rate, for each elastic-phase damping of --dampings, with a history row
every 0.002 throughout and with the comparison's rows (every 0.02, every 0.002 from 0.48 to 0.6),
and writes one row per run: the first contact's onset and the robust onset, each relative to the
model's, and the difference between the two spacings per damping; for the first damping also a
control, the rows every 0.002 in a run to theta 1 with its snapshot there (no bit may change).
Run it with another package first on PYTHONPATH (a worktree of another commit: 7e4956e has the
short last step per row that yade_landing_L100_mu0.1.csv measured) to measure another landing.

    .venv/bin/python benchmarks/bench_yade_landing.py --cache DIR --out benchmarks/results/yade_landing_L100_mu0.1.csv
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import dem_reference
from linmodel import Scene, simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dem_onset import write_table  # noqa: E402  (the onset benchmarks' one CSV writer)

FIELDS = ["history", "history_dtheta", "history_fine", "yade_damping_elastic", "onset", "onset_model", "onset_rel",
          "robust_onset", "robust_onset_model", "robust_rel", "onset_rel_spread", "robust_rel_spread", "wall_seconds",
          "path"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--theta-end", type=float, default=0.7, help="a little past the onset (0.535)")
    ap.add_argument("--dampings", default="0.1,0.3", help="YADE's elastic-phase local dampings")
    ap.add_argument("--cache", type=Path, default=None, help="keep the DEM runs here (a rerun reuses them)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    sc = Scene(L=100, mu=0.1)
    eng = dem_reference.get_engine("yade")
    base = dem_reference.default_protocol(sc)
    every = eng.comparison_protocol(base, 1.0, sc).replace(theta_end=a.theta_end, snapshots=(0.4,),
                                                          history_dtheta=0.002, rate=base.rate, rate_elastic=None)
    spacings = {"every 0.002": every,
                "the comparison's": every.replace(history_dtheta=base.history_dtheta, history_fine=(0.48, 0.6, 10))}
    model = simulate(sc, theta_end=a.theta_end, dtheta=1e-4)
    onset_model, robust_model = float(model.onset_theta_exact), model.summary["onset_theta_robust"]
    def row(name, prot, opts, damping):
        run = dem_reference.load(dem_reference.run(eng, sc, prot, opts, cache_dir=a.cache, progress=False))
        o, ro = run.onset(), run.robust_onset()
        r = dict(history=name, history_dtheta=prot.history_dtheta,
                 history_fine=" ".join(f"{x:g}" for x in prot.history_fine), yade_damping_elastic=damping,
                 onset=o, onset_model=onset_model, onset_rel=o / onset_model - 1, robust_onset=ro,
                 robust_onset_model=robust_model, robust_rel=ro / robust_model - 1,
                 wall_seconds=run.meta.get("wall_seconds"), path=run.path.name)
        print(r, flush=True)
        return r

    rows = []
    dampings = [float(x) for x in a.dampings.split(",")]
    for damping in dampings:
        opts = eng.make_options(damping_elastic=damping)
        pair = [row(name, prot, opts, damping) for name, prot in spacings.items()]
        for r in pair:  # how far the two spacings put the onsets apart, in units of the model's
            r["onset_rel_spread"] = abs(pair[0]["onset_rel"] - pair[1]["onset_rel"])
            r["robust_rel_spread"] = abs(pair[0]["robust_rel"] - pair[1]["robust_rel"])
        rows += pair
        if damping == dampings[0]:
            # the control: the same rows to a later end, a snapshot elsewhere (must change no bit)
            rows.append(row("every 0.002, to theta 1, a snapshot there", every.replace(theta_end=1.0, snapshots=(1.0,)),
                            opts, damping))
    write_table(a.out, "bench_yade_landing.py", argv, "YADE, L = 100, mu = 0.1, the comparison protocol at the "
                "default rate; history every 0.002 against the comparison's rows", FIELDS, rows)


if __name__ == "__main__":
    main()
