"""A k_n ladder: is the static remainder of the DEM's pre-onset T field and of its early onset at
L = 100 geometric nonlinearity (falls as 1/k_n), round-off (grows with k_n) or neither (flat)?

Runs each engine at each normal stiffness of --kns (``dem_reference.Units(kn=...)``), the wall rate
scaled with ``sqrt(m / k_n)`` (``default_protocol(scene, units=...)``: the same theta per elastic
time, so the same quasi-static-ness) and every other protocol choice the engine's comparison
protocol at that scene (``Engine.comparison_protocol``), on two scenes:

(a) ``--L``, ``--mu-field`` (0.5), theta 0 to --theta-field (2): the relative L2 difference of T
    at each snapshot against the model's, the comparison's "pre-onset T" row (all contacts,
    ``comparisons.measures.relative_l2``), the same over the eta contacts alone, the largest
    relative difference of an eta contact's T (contacts carrying at least a tenth of the largest T)
    and the RMS difference of T (in m g: an offset that does not grow with theta is not a lag);
(b) ``--L``, ``--mu-onset`` (0.1), theta 0 to --theta-onset (0.7), a history row every
    --onset-spacing: the onset (first contact at its Coulomb limit) and the robust onset relative
    to the model's, as ``bench_dem_onset.py`` measures them, and (its ``row_T_*``) the T of the
    model's first-slip row at --snapshot (before any slip) against the model's (theta = 0.4).

One row per run, with the run's wall seconds (a cached run keeps the seconds it took). The CSV is
rewritten after every run, so an interrupted ladder keeps what it measured.

    .venv/bin/python benchmarks/bench_dem_kn.py --cache /work/cache-knladder --out benchmarks/results/dem_kn_ladder_L100.csv

(the committed table: the runs made piecewise into that cache with --parts / --kns / --engines,
then written with --only-cached; YADE at k_n = 1e8 had not settled in two tries of 12 minutes and is not in it)
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_dem_onset import thinned, write_table

import dem_reference
from comparisons.mapping import dem_fields
from comparisons.measures import relative_l2
from linmodel import Scene, simulate
from linmodel.coulomb import first_slip_row, onset_from_ratio_history

FIELDS = ["part", "engine", "kn", "settle_tol", "L", "mu", "theta_end", "rate", "rate_elastic", "rate_theta_per_t0", "history_dtheta", "theta",
          "T_rel_l2", "T_eta_rel_l2", "T_eta_max_rel", "T_rms_diff", "N_rel_l2",
          "onset_fine", "onset_coarse", "onset_model", "fine_rel", "coarse_rel",
          "robust_onset", "robust_onset_model", "robust_rel", "row_T_rel_l2", "row_T_max_rel", "wall_seconds", "path"]

BIG = 0.1  # an eta contact enters the max relative difference when its model T is this share of the largest
# (near-zero T, at the corners, would make any difference infinitely large)


def protocol_for(engine, scene, kn, theta_end, snapshots, **replace):
    """The engine's comparison protocol at this scene in units with ``kn`` (the rate scaled with
    sqrt(m / k_n) by ``default_protocol``)."""
    units = dem_reference.Units(kn=kn)
    base = dem_reference.default_protocol(scene, units=units, theta_end=theta_end, snapshots=tuple(snapshots))
    return engine.comparison_protocol(base, None, scene).replace(**replace)


def field_errors(run, model, thetas):
    """Per snapshot theta: T against the model's (the comparison's row, eta only, largest eta) and N."""
    lat = model.ops.lat
    eta = np.asarray(lat.is_eta, bool)
    out = {}
    b0 = run.bodies(0.0)
    for t in thetas:
        d = dem_fields(run, t, model.ops, bodies0=b0)
        s = model.state(t)
        Tm, Td = s.T, d["T"]
        big = eta & (np.abs(Tm) > BIG * np.abs(Tm[eta]).max())
        out[t] = dict(T_rel_l2=relative_l2(Td, Tm), T_eta_rel_l2=relative_l2(Td[eta], Tm[eta]),
                      T_eta_max_rel=float(np.max(np.abs(Td[big] / Tm[big] - 1))),
                      T_rms_diff=float(np.sqrt(np.mean((Td - Tm) ** 2))), N_rel_l2=relative_l2(d["N"], s.N))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--kns", default="1e8,1e9,1e10", help="normal stiffnesses k_n (2a = m = g = 1)")
    ap.add_argument("--engines", default="yade,liggghts")
    ap.add_argument("--parts", default="field,onset", help="field: (a), onset: (b)")
    ap.add_argument("--mu-field", type=float, default=0.5)
    ap.add_argument("--theta-field", type=float, default=2.0, help="snapshots at every integer theta up to it")
    ap.add_argument("--mu-onset", type=float, default=0.1)
    ap.add_argument("--theta-onset", type=float, default=0.7, help="a little past the onset (0.535 at L = 100)")
    ap.add_argument("--onset-spacing", type=float, default=0.002, help="history spacing of the onset runs")
    ap.add_argument("--snapshot", type=float, default=0.4, help="onset runs: the first-slip row's T at this theta")
    ap.add_argument("--cache", type=Path, default=None, help="keep the DEM runs here (a rerun reuses them)")
    ap.add_argument("--only-cached", action="store_true", help="skip the runs --cache does not hold (run nothing)")
    ap.add_argument("--settle-tols", default=None,
                    help="a ladder of the settling's unbalanced-force tolerance (default: the protocol's own)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    kns = [float(k) for k in a.kns.split(",")]
    tols = [None] if a.settle_tols is None else [float(t) for t in a.settle_tols.split(",")]
    engines = [dem_reference.get_engine(e) for e in a.engines.split(",")]
    parts = a.parts.split(",")
    rows = []

    def save():
        write_table(a.out, "bench_dem_kn.py", argv, f"k_n ladder at L = {a.L}: (field) mu = {a.mu_field:g}, "
                    f"theta 0-{a.theta_field:g}, T and N against the model's per snapshot; (onset) mu = "
                    f"{a.mu_onset:g}, theta 0-{a.theta_onset:g}, history every {a.onset_spacing:g}; the rate "
                    "scaled with sqrt(m/k_n), otherwise each engine's comparison protocol", FIELDS, rows)

    def get(eng, sc, prot):
        """The run (None: not cached and --only-cached)."""
        if a.only_cached and dem_reference.cached_result(eng, sc, prot, None, a.cache) is None:
            print(f"{eng.name} L={sc.L} mu={sc.mu:g} kn={prot.units.kn:g}: not cached, skipped", flush=True)
            return None
        return dem_reference.load(dem_reference.run(eng, sc, prot, cache_dir=a.cache, progress=False))

    def base_row(part, eng, kn, sc, prot, run):
        return dict(part=part, engine=eng.name, kn=kn, settle_tol=prot.settle_tol, L=sc.L, mu=sc.mu, theta_end=prot.theta_end, rate=prot.rate,
                    rate_elastic=prot.rate_elastic,
                    rate_theta_per_t0=prot.units.theta_per_t0(prot.rate), history_dtheta=prot.history_dtheta,
                    wall_seconds=run.meta.get("wall_seconds"), path=run.path.name)

    if "field" in parts:
        sc = Scene(L=a.L, mu=a.mu_field)
        snaps = [float(t) for t in range(1, int(np.floor(a.theta_field)) + 1)]
        model = simulate(sc, theta_end=a.theta_field, dtheta=1e-4, snapshots=[0.0] + snaps)
        if model.onset_theta_exact is not None and model.onset_theta_exact <= snaps[-1]:
            raise SystemExit(f"the model's onset {model.onset_theta_exact:.4f} comes before theta = {snaps[-1]:g}")
        for kn, tol in [(kn, tol) for kn in kns for tol in tols]:
            for eng in engines:
                prot = protocol_for(eng, sc, kn, a.theta_field, snaps,
                                    **({} if tol is None else dict(settle_tol=tol)))
                if (run := get(eng, sc, prot)) is None:
                    continue
                onset = run.onset()
                if onset is not None and onset <= snaps[-1]:
                    print(f"{eng.name} kn={kn:g}: onset {onset:.4f} before theta = {snaps[-1]:g}", flush=True)
                for t, err in field_errors(run, model, snaps).items():
                    rows.append(dict(base_row("field", eng, kn, sc, prot, run), theta=t, **err))
                    print(rows[-1], flush=True)
                save()
    if "onset" in parts:
        sc = Scene(L=a.L, mu=a.mu_onset)
        model = simulate(sc, theta_end=a.theta_onset, dtheta=1e-4, snapshots=[0.0, a.snapshot])
        onset_model = float(model.onset_theta_exact)
        robust_model = model.summary["onset_theta_robust"]
        if a.snapshot >= onset_model:
            raise SystemExit(f"--snapshot {a.snapshot:g} is past the model's onset {onset_model:.4f}")
        oc = model.summary["onset_contact"]
        row_mask = first_slip_row(model.ops.lat, model.ops.lat.contact_id(oc["i"], oc["j"], oc["dir"]))
        T_model = model.state(a.snapshot).T[row_mask]
        big = np.abs(T_model) > 1e-3 * np.abs(T_model).max()  # as bench_dem_onset.py: not the corner's
        for kn, tol in [(kn, tol) for kn in kns for tol in tols]:
            for eng in engines:
                prot = protocol_for(eng, sc, kn, a.theta_onset, (a.snapshot,), history_dtheta=a.onset_spacing,
                                    **({} if tol is None else dict(settle_tol=tol)))
                coarse = protocol_for(eng, sc, kn, a.theta_onset, ()).history_dtheta  # the comparison's spacing
                if (run := get(eng, sc, prot)) is None:
                    continue
                h = run.history()
                th, r = h["theta"].to_numpy(float), h["max_ratio"].to_numpy(float)
                fine = onset_from_ratio_history(th, r)
                coarse_onset = onset_from_ratio_history(*thinned(th, r, coarse))
                robust = run.robust_onset()
                T_dem = dem_fields(run, a.snapshot, model.ops)["T"][row_mask]
                rows.append(dict(
                    base_row("onset", eng, kn, sc, prot, run), onset_fine=fine, onset_coarse=coarse_onset,
                    onset_model=onset_model, fine_rel=None if fine is None else fine / onset_model - 1,
                    coarse_rel=None if coarse_onset is None else coarse_onset / onset_model - 1,
                    robust_onset=robust, robust_onset_model=robust_model,
                    robust_rel=None if robust is None or robust_model is None else robust / robust_model - 1,
                    row_T_rel_l2=relative_l2(T_dem, T_model),
                    row_T_max_rel=float(np.max(np.abs(T_dem[big] / T_model[big] - 1)))))
                print(rows[-1], flush=True)
                save()


if __name__ == "__main__":
    main()
