"""``make compare``: the model and DEM engine(s) on the same scene, every measure, a report.

Pairs compared: the paper's rigid-wall model against each engine (stiff DEM walls: the
cross-check of the paper's claim), the elastic-wall model with the DEM's own wall stiffness
against each engine (like with like), and engine against engine when there are two or more.
"""
from __future__ import annotations

import dataclasses
import itertools
import platform
import time
from pathlib import Path

import numpy as np

import dem_reference
import linmodel
from linmodel import io
from linmodel.outdir import OutputFolder

from . import figures as F
from .compare import compare_sides, verdict
from .report import report_text, rows_csv
from .sides import dem_side, model_side

SLIDING_RATE_FACTOR = 0.25  # of dem_reference's default rate, for engines that slow down where contacts slide


def snapshot_thetas(theta_end: float):
    return [float(t) for t in range(1, int(np.floor(theta_end)) + 1)]


def model_variants(scene, kw):
    """The paper's rigid-wall model and the model with the DEM's wall stiffness (sliding walls;
    a fixed wall holds its particles itself, so it has no stiffness to match): [(label, scene)]."""
    variants = [("model, rigid walls", dataclasses.replace(scene, kw=None))]
    if scene.walls == "sliding":
        variants.append((f"model, k_w = {kw:g}", dataclasses.replace(scene, kw=kw)))
    return variants


def model_sides(scene, kw, theta_end, dtheta, snaps, progress):
    sides = []
    for label, sc in model_variants(scene, kw):
        if progress:
            print(f"[compare] {label}: L = {sc.L}, theta 0..{theta_end}, dtheta = {dtheta}", flush=True)
        res = linmodel.simulate(sc, theta_end=theta_end, dtheta=dtheta, snapshots=[0.0] + snaps, progress=progress)
        sides.append(model_side(res, label))
    return sides


def engine_protocols(scene, engines, theta_end, snaps, rate_factor, protocol=None):
    """The protocol each engine runs: ``protocol`` for all, or each engine's comparison default."""
    if protocol is not None:
        return {e.name: protocol for e in engines}
    base = dem_reference.default_protocol(scene, theta_end=theta_end, snapshots=tuple(snaps))
    return {e.name: e.comparison_protocol(base, rate_factor) for e in engines}


def dem_sides(scene, engines, protocols, options, cache, progress, ops):
    sides = []
    for eng in engines:
        prot = protocols[eng.name]
        if progress:
            print(f"[compare] {eng.name}: L = {scene.L}, walls k_w = {prot.kw_for(scene):g} k_n", flush=True)
        path = dem_reference.run(eng, scene, prot, options.get(eng.name), cache, progress=progress)
        side = dem_side(dem_reference.load(path), ops, eng.title, eng.name)
        side.info.update(version=eng.version(), rate=prot.rate, rate_elastic=prot.rate_elastic)
        sides.append(side)
    return sides


def plan(scene, engines, theta_end, rate_factor=SLIDING_RATE_FACTOR, protocol=None, options=None):
    """Everything decided before a run, checked: (engines, options, protocols, kw, snapshot thetas).
    DEMError for a missing engine, RequestError for what an engine cannot run."""
    engines = [dem_reference.get_engine(e) for e in engines]
    for e in engines:  # before any model run: a missing engine is found at once
        if not e.available():
            raise dem_reference.DEMError(e.missing())
    options = {e.name: (options or {}).get(e.name) or e.Options() for e in engines}
    snaps = snapshot_thetas(theta_end)
    protocols = engine_protocols(scene, engines, theta_end, snaps, rate_factor, protocol)
    for e in engines:
        e.check(scene, protocols[e.name], options[e.name])
    kws = {p.kw_for(scene) for p in protocols.values()} or {dem_reference.Protocol().kw_rigid}
    if len(kws) != 1:
        raise dem_reference.RequestError(f"every engine must use the same wall stiffness, got {sorted(kws)}")
    return engines, options, protocols, kws.pop(), snaps


def compare_and_write(folder, scene, protocols, options, dtheta, theta_end, models, dem, snaps, t0):
    """Every pair compared, the figures, rows.csv, the report and summary.json in ``folder``."""
    pairs = [(m, d) for d in dem for m in models] + list(itertools.combinations(dem, 2))
    results = [(a, b, *compare_sides(a, b)) for a, b in pairs]
    figs = F.report_figures(folder, [models[0]] + dem, results, snaps) if dem else {}
    summary = _summary(scene, protocols, options, dtheta, theta_end, models, dem, results, figs,
                       time.perf_counter() - t0)
    io.write_text(folder.record("rows.csv"), rows_csv(results))
    if dem:
        io.write_text(folder.record("report.md"), report_text(scene, protocols, dtheta, models, dem, results, figs,
                                                               summary))
    io.write_json(folder.record("summary.json"), summary)
    return summary, results


def run_compare(scene, engines=("yade",), theta_end=20.0, dtheta=1e-4, out="reports/compare",
                cache=None, progress=True, protocol=None, options=None, rate_factor=SLIDING_RATE_FACTOR,
                overwrite=False):
    """Run everything, write ``out/report.md``, ``out/summary.json``, ``out/rows.csv`` and the
    figures. ``engines``: names in ``dem_reference.ENGINES``; ``options``: engine name -> its options."""
    t0 = time.perf_counter()
    cache = Path(cache) if cache is not None else dem_reference.DEFAULT_CACHE
    engines, options, protocols, kw, snaps = plan(scene, engines, theta_end, rate_factor, protocol, options)
    with OutputFolder(out, "comparisons run", overwrite=overwrite) as folder:  # checked and locked before any run
        models = model_sides(scene, kw, theta_end, dtheta, snaps, progress)
        dem = dem_sides(scene, engines, protocols, options, cache, progress, models[0].ops)
        summary, _ = compare_and_write(folder, scene, protocols, options, dtheta, theta_end, models, dem, snaps, t0)
    return summary


def _summary(scene, protocols, options, dtheta, theta_end, models, dem, results, figs, seconds):
    comps = []
    for a, b, rows, det in results:
        npass, n = verdict(rows)
        comps.append(dict(a=a.name, b=b.name, walls_a=a.walls, walls_b=b.walls, passed=npass, asserted=n,
                          rows=[r.as_dict() for r in rows]))
    sides = models + dem
    return dict(
        scene=scene.to_dict(), protocols={k: p.to_dict() for k, p in protocols.items()},
        options={k: o.to_dict() for k, o in options.items()}, model_dtheta=dtheta, theta_end=theta_end,
        run_seconds={s.info.get("engine", s.name): s.seconds for s in sides},
        engines={s.info["engine"]: s.info.get("version") for s in dem},
        dem_rates={s.info["engine"]: s.info.get("rate") for s in dem},
        onset={s.info.get("engine", s.name): s.onset for s in sides},
        comparisons=comps, figures=figs, total_seconds=seconds,
        machine=dict(python=platform.python_version(), node=platform.node(), cpu=platform.processor()),
    )
