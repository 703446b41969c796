"""``make compare``: the model and DEM engine(s) on the same scene, every measure, a report.

Pairs compared: the paper's rigid-wall model against each engine (stiff DEM walls: the
cross-check of the paper's claim), the elastic-wall model with the DEM's own wall stiffness
against each engine (like with like), and engine against engine when there are two or more.
"""
from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import itertools
import platform
import time
from pathlib import Path

import numpy as np

import dem_reference
import linmodel
from dem_reference.engine import check_request
from dem_reference.process import RunStopped, kill_running, stop_running
from linmodel import infra
from linmodel.outdir import OutputFolder
from linmodel.provenance import environment
from linmodel.scene import RUN

from . import figures as F
from .compare import compare_sides, verdict
from .ensemble import ensemble_spread
from .report import report_text, rows_csv
from .sides import dem_side, model_side

# None: each engine's own choice of the sliding-phase rate (``Engine.comparison_protocol``)
SLIDING_RATE_FACTOR = None


def snapshot_thetas(theta_end: float):
    return [float(t) for t in range(1, int(np.floor(theta_end)) + 1)]


def model_variants(scene, kw):
    """The paper's rigid-wall model and the model with the DEM's wall stiffness (sliding walls;
    a fixed wall holds its particles itself, so it has no stiffness to match): [(label, scene)]."""
    variants = [("model, rigid walls", dataclasses.replace(scene, kw=None))]
    if scene.walls == "sliding":
        variants.append((f"model, k_w = {kw:g}", dataclasses.replace(scene, kw=kw)))
    return variants


def model_run(label, scene, theta_end, dtheta, snaps, progress=False):
    """One model variant (a ``model_variants`` entry) run and made a comparison side."""
    if progress:
        print(f"[compare] {label}: L = {scene.L}, theta 0..{theta_end}, dtheta = {dtheta}", flush=True)
    res = linmodel.simulate(scene, theta_end=theta_end, dtheta=dtheta, snapshots=[0.0] + list(snaps), progress=progress)
    return model_side(res, label)


def model_sides(scene, kw, theta_end, dtheta, snaps, progress):
    return [model_run(label, sc, theta_end, dtheta, snaps, progress) for label, sc in model_variants(scene, kw)]


def engine_protocols(scene, engines, theta_end, snaps, rate_factor, protocol=None):
    """The protocol each engine runs: ``protocol`` for all, or each engine's comparison default."""
    if protocol is not None:
        return {e.name: protocol for e in engines}
    base = dem_reference.default_protocol(scene, theta_end=theta_end, snapshots=tuple(snaps))
    return {e.name: e.comparison_protocol(base, rate_factor, scene) for e in engines}


def start_engines(scene, engines, protocols, options, cache, progress, parallel=True, limits=None):
    """Start every engine's run (or find it cached, or resume it); a dict name -> future of its
    result path.

    Side by side, one thread per engine around ``dem_reference.run`` (each engine is its own
    subprocess on one core), so ``ENGINE=all`` costs the slowest engine, not the sum; the
    model runs meanwhile in the calling thread. When one fails, the others are asked to
    checkpoint and stop at once (their work is kept for a rerun). ``parallel=False`` runs them
    one after another (for timing an engine alone on a shared machine), none after a failure."""
    def one(eng):
        prot = protocols[eng.name]
        if progress:
            print(f"[compare] {eng.name}: L = {scene.L}, walls k_w = {prot.kw_for(scene):g} k_n", flush=True)
        t0 = time.perf_counter()
        path = dem_reference.run(eng, scene, prot, options.get(eng.name), cache, progress=progress, limits=limits)
        return path, time.perf_counter() - t0

    if not parallel:
        out, failed = {}, False
        for eng in engines:
            f = concurrent.futures.Future()
            if failed:
                f.set_exception(RunStopped(f"{eng.title} run not started: an engine before it failed"))
            else:
                try:
                    f.set_result(one(eng))
                except Exception as e:
                    f.set_exception(e)
                    failed = True
            out[eng.name] = f
        return out
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=max(1, len(engines)), thread_name_prefix="dem")
    futures = {eng.name: pool.submit(one, eng) for eng in engines}
    for eng in engines:
        futures[eng.name].add_done_callback(functools.partial(_stop_the_others, eng))
    pool.shutdown(wait=False)
    return futures


def _stop_the_others(eng, future):
    e = future.exception()
    if e is not None and not isinstance(e, RunStopped):
        stop_running(f"{eng.title} failed beside it")


def _first_line(e) -> str:
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def failure_report(engines, futures) -> str:
    """What failed, and what of the others is kept: finished runs (in the cache) and runs stopped
    with a checkpoint (a rerun of the same command resumes them)."""
    outcomes = {eng.name: futures[eng.name].exception() for eng in engines}
    failed = [eng for eng in engines if outcomes[eng.name] is not None and not isinstance(outcomes[eng.name], RunStopped)]
    stopped = [eng for eng in engines if isinstance(outcomes[eng.name], RunStopped)]
    first = failed[0] if failed else stopped[0]
    kept = []
    for eng in engines:
        e = outcomes[eng.name]
        if e is None:
            kept.append(f"{eng.title} finished ({futures[eng.name].result()[0]})")
        elif isinstance(e, RunStopped) and e.theta is not None:
            kept.append(f"{eng.title} checkpointed at theta = {e.theta:.6g} ({e.work})")
        elif isinstance(e, RunStopped) and e.work is not None and eng is not first:
            kept.append(f"{eng.title} stopped before its first checkpoint")
    lines = [_first_line(outcomes[first.name])]
    if kept:
        lines.append("Kept: " + "; ".join(kept) + ". Rerunning the same command reuses the finished runs and "
                     "resumes the checkpointed ones.")
    rest = str(outcomes[first.name]).split("\n", 1)
    return "\n".join(lines + rest[1:])


def dem_sides(engines, protocols, futures, ops):
    """The DEM sides, once every engine has finished; if one failed, DEMError (``failure_report``)
    once the others have stopped (a half-run comparison is no comparison)."""
    try:
        concurrent.futures.wait(list(futures.values()))
    except BaseException:  # interrupted: stop them (each checkpoints), a second interrupt kills them
        stop_running("interrupted")
        try:
            concurrent.futures.wait(list(futures.values()))
        finally:
            kill_running()
        raise
    if any(f.exception() is not None for f in futures.values()):
        raise dem_reference.DEMError(failure_report(engines, futures))
    sides = []
    for eng in engines:
        path, waited = futures[eng.name].result()
        prot = protocols[eng.name]
        side = dem_side(dem_reference.load(path), ops, eng.title, eng.name)
        side.info.update(version=eng.version(), rate=prot.rate, rate_elastic=prot.rate_elastic,
                         waited_seconds=waited)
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
        check_request(e, scene, protocols[e.name], options[e.name])
    kws = {p.kw_for(scene) for p in protocols.values()} or {dem_reference.Protocol().kw_rigid}
    if len(kws) != 1:
        raise dem_reference.RequestError(f"every engine must use the same wall stiffness, got {sorted(kws)}")
    return engines, options, protocols, kws.pop(), snaps


def compare_and_write(folder, scene, protocols, options, dtheta, theta_end, models, dem, snaps, t0, spread=None,
                      extra=None):
    """Every pair compared (late, chaotic measures against ``spread``, the model's round-off
    ensemble, if given), the figures, rows.csv, the report and summary.json in ``folder``."""
    pairs = [(m, d) for d in dem for m in models] + list(itertools.combinations(dem, 2))
    results = [(a, b, *compare_sides(a, b, spread=spread)) for a, b in pairs]
    figs = F.report_figures(folder, [models[0]] + dem, results, snaps) if dem else {}
    summary = _summary(scene, protocols, options, dtheta, theta_end, models, dem, results, figs,
                       time.perf_counter() - t0)
    summary.update(extra or {}, ensemble=spread.to_dict() if spread is not None else None)
    infra.write_text(folder.record("rows.csv"), rows_csv(results))
    if dem:
        infra.write_text(folder.record("report.md"), report_text(scene, protocols, dtheta, models, dem, results, figs,
                                                               summary))
    infra.write_json(folder.record("summary.json"), summary)
    return summary, results


def run_compare(scene, engines=(dem_reference.DEFAULT_ENGINE,), theta_end=RUN.theta_end, dtheta=RUN.dtheta,
                out="reports/compare",
                cache=None, progress=True, protocol=None, options=None, rate_factor=SLIDING_RATE_FACTOR,
                overwrite=False, parallel=True, ensemble=0, limits=None):
    """Run everything, write ``out/report.md``, ``out/summary.json``, ``out/rows.csv`` and the
    figures. ``engines``: names in ``dem_reference.ENGINES``; ``options``: engine name -> its options;
    ``ensemble``: that many round-off perturbed runs of the rigid-wall model, whose spread widens
    the tolerance of the late, chaotic measures to ``max(tolerance, 2 std)`` (``ensemble.py``);
    ``limits``: each engine's ``dem_reference.RunLimits`` (stall, time limit, checkpoints)."""
    t0 = time.perf_counter()
    cache = Path(cache) if cache is not None else dem_reference.DEFAULT_CACHE
    engines, options, protocols, kw, snaps = plan(scene, engines, theta_end, rate_factor, protocol, options)
    with OutputFolder(out, "comparisons run", overwrite=overwrite) as folder:  # checked and locked before any run
        futures = start_engines(scene, engines, protocols, options, cache, progress, parallel, limits)
        try:
            models = model_sides(scene, kw, theta_end, dtheta, snaps, progress)
            spread = (ensemble_spread(models[0], theta_end, dtheta, snaps, ensemble, cache, progress=progress)
                      if ensemble else None)
        except BaseException:  # the engines checkpoint and stop; a second interrupt kills them
            stop_running("the model side failed")
            try:
                concurrent.futures.wait(list(futures.values()))
            finally:
                kill_running()
            raise
        dem = dem_sides(engines, protocols, futures, models[0].ops)
        summary, _ = compare_and_write(folder, scene, protocols, options, dtheta, theta_end, models, dem, snaps, t0,
                                       spread, dict(engines_side_by_side=bool(parallel and len(engines) > 1)))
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
        # this request's wait for each engine: a cached run is a few seconds
        dem_waited_seconds={s.info["engine"]: s.info.get("waited_seconds") for s in dem},
        engines={s.info["engine"]: s.info.get("version") for s in dem},
        dem_rates={s.info["engine"]: s.info.get("rate") for s in dem},
        onset={s.info.get("engine", s.name): s.onset for s in sides},
        comparisons=comps, figures=figs, total_seconds=seconds,
        machine=dict(python=platform.python_version(), node=platform.node(), cpu=platform.processor()),
        environment=environment(),
    )
