"""``make compare``: the model and DEM engine(s) on the same scene, every measure, a report.

Pairs compared: the paper's rigid-wall model against each engine (stiff DEM walls: the
cross-check of the paper's claim), the elastic-wall model with the DEM's own wall stiffness
against each engine (like with like), and engine against engine when there are two or more.
"""
from __future__ import annotations

import concurrent.futures
import functools
import itertools
import math
import platform
import threading
import time
from pathlib import Path

import numpy as np

import dem_reference
import linmodel
from dem_reference.engine import check_request
from dem_reference.geometry import Geometry
from dem_reference.process import RunStopped, kill_running, stop_running, stops
from dem_reference.protocol import history_fine_around
from linmodel import infra
from linmodel.outdir import OutputFolder
from linmodel.provenance import environment
from linmodel.scene import RUN, SceneError

from . import figures as F
from . import variants as V
from .compare import claims, compare_sides, verdict
from .report import claims_csv, report_text, rows_csv
from .sides import model_side

# None: each engine's own choice of the sliding-phase rate (``Engine.comparison_protocol``)
SLIDING_RATE_FACTOR = None


# what a comparison writes into its folder
REPORT_OUTPUTS = ("report.md", "summary.json", "rows.csv", "claims.csv") + F.REPORT_FIGURES


def snapshot_thetas(theta_end: float):
    return [float(t) for t in range(1, int(np.floor(theta_end)) + 1)]


def model_variants(scene, kw):
    """The compared model sides: [(label, scene)] (the paper's rigid walls; the DEM's walls for
    sliding scenes: a fixed wall holds its particles itself, so it has no stiffness to match)."""
    return [(r.label, r.scene) for r in V.model_runs(scene, kw, 1.0, variants=False)]


def model_run(label, scene, theta_end, dtheta, snaps, progress=False):
    """One model run made a comparison side (not cached: for a quick look and the benchmarks)."""
    res = linmodel.simulate(scene, theta_end=theta_end, dtheta=dtheta, snapshots=[0.0] + list(snaps), progress=progress)
    return model_side(res, label)


def engine_protocols(scene, engines, theta_end, snaps, rate_factor, protocol=None):
    """The protocol each engine runs: ``protocol`` for all, or each engine's comparison default."""
    if protocol is not None:
        return {e.name: protocol for e in engines}
    base = dem_reference.default_protocol(scene, theta_end=theta_end, snapshots=tuple(snaps))
    # the onsets are read off the history: rows closer together where the first contacts reach
    # their limit (the model's elastic onset with the DEM's walls)
    base = base.replace(history_fine=history_fine_around(Geometry(scene, base).model_onset, base))
    return {e.name: e.comparison_protocol(base, rate_factor, scene) for e in engines}


def start_engines(scene, engines, protocols, options, cache, progress, parallel=True, variants=True,
                  limits=None, jobs=None, ended=None):
    """Start every engine's runs (or find them cached): a dict name -> future of
    ``[(label, protocol, path, seconds)]``, the engine's run first, then its uncertainty variants.

    Side by side, one thread per engine around ``dem_reference.run`` (each engine is its own
    subprocess on one core, its runs one after another), so ``ENGINE=all`` costs the slowest
    engine, not the sum; the model runs meanwhile. ``jobs`` (``--dem-jobs``) runs that many DEM
    processes at once over all the runs (every engine's reference first, then the variants, the
    slowest wall rate first): more than the engines for a machine with the cores, and as many as
    the engines still uses the slot of an engine whose runs are cached or done.
    ``parallel=False`` runs the engines one after another (for timing an engine alone on a shared
    machine), none after a failure. When one fails, the others are asked to checkpoint and stop at
    once (their work is kept for a rerun). ``ended``: a dict that gets each engine's time
    (``time.perf_counter``) at the end of its last run."""
    plans = {eng.name: V.engine_runs(eng, protocols[eng.name], options.get(eng.name), variants) for eng in engines}

    n_stops = stops()[0]

    def one_run(eng, label, prot, opts):
        # a run queued behind a stopped one (Ctrl-C, SIGTERM, a failure) must not start in its slot
        if stops()[0] != n_stops:
            raise RunStopped(f"{label} not started: the runs were asked to stop ({stops()[1]})")
        if progress:
            print(f"[compare] {label}: L = {scene.L}, walls k_w = {prot.kw_for(scene):g} k_n", flush=True)
        t0 = time.perf_counter()
        path = dem_reference.run(eng, scene, prot, opts, cache, progress=progress, limits=limits)
        t1 = time.perf_counter()
        if ended is not None:  # before the future is done: whoever waits on it reads this
            ended[eng.name] = max(ended.get(eng.name, t1), t1)
        return label, prot, path, t1 - t0

    def one(eng):
        return [one_run(eng, *r) for r in plans[eng.name]]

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
    check_dem_jobs(jobs)
    if jobs is None:
        pool = concurrent.futures.ThreadPoolExecutor(max_workers=max(1, len(engines)), thread_name_prefix="dem")
        futures = {eng.name: pool.submit(one, eng) for eng in engines}
        for eng in engines:
            futures[eng.name].add_done_callback(functools.partial(_stop_the_others, eng))
    else:
        pool = concurrent.futures.ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="dem")
        def slowest_first(t):  # (its index, engine, (label, protocol, options)); rate None: the default's
            rate = t[2][1].rate
            return t[0] > 0, math.inf if rate is None else rate

        order = sorted(((k, eng, r) for eng in engines for k, r in enumerate(plans[eng.name])), key=slowest_first)
        runs = {eng.name: [None] * len(plans[eng.name]) for eng in engines}
        for k, eng, r in order:
            runs[eng.name][k] = pool.submit(one_run, eng, *r)
        every = [f for fs in runs.values() for f in fs]
        for eng in engines:  # a failed run stops the running ones and cancels those not started
            for f in runs[eng.name]:
                f.add_done_callback(functools.partial(_stop_the_others, eng, queued=every))
        futures = {eng.name: _all_of(runs[eng.name], eng) for eng in engines}
    pool.shutdown(wait=False)
    return futures


def check_dem_jobs(jobs):
    """``--dem-jobs``: None (one DEM process per engine) or a whole number >= 1."""
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise SceneError(f"--dem-jobs must be a whole number >= 1, got {jobs!r}")


def _all_of(futures, eng) -> concurrent.futures.Future:
    """One future of the list of ``futures``' results, in their order, once every one is done; its
    exception is the first failure in that order (a stop asked of the others comes after it; a run
    cancelled before it started counts as stopped)."""
    out = concurrent.futures.Future()
    left, lock = [len(futures)], threading.Lock()

    def error(f):
        if f.cancelled():
            return RunStopped(f"{eng.title} run not started: a DEM run beside it failed")
        return f.exception()

    def done(_):
        with lock:
            left[0] -= 1
            if left[0]:
                return
        errors = [e for e in map(error, futures) if e is not None]
        failed = [e for e in errors if not isinstance(e, RunStopped)]
        if errors:
            out.set_exception((failed or errors)[0])
        else:
            out.set_result([f.result() for f in futures])

    for f in futures:
        f.add_done_callback(done)
    return out


def _stop_the_others(eng, future, queued=()):
    if future.cancelled():
        return
    e = future.exception()
    if e is not None and not isinstance(e, RunStopped):
        for f in queued:
            f.cancel()  # only those not started yet
        stop_running(f"{eng.title} failed beside it")


def stop_engines(futures, why: str):
    """Ask every running engine to checkpoint and stop, and wait for them; a second interrupt
    while waiting kills them (their last checkpoint is kept)."""
    stop_running(why)
    try:
        concurrent.futures.wait(list(futures.values()))
    finally:
        kill_running()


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
            kept.append(f"{eng.title} finished ({futures[eng.name].result()[0][2]})")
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


def dem_sides(engines, futures, ops):
    """The DEM sides (each with its variants), once every engine has finished; if one failed,
    DEMError (``failure_report``) once the others have stopped (a half-run comparison is no
    comparison)."""
    try:
        concurrent.futures.wait(list(futures.values()))
    except BaseException:
        stop_engines(futures, "interrupted")
        raise
    if any(f.exception() is not None for f in futures.values()):
        raise dem_reference.DEMError(failure_report(engines, futures))
    sides = []
    for eng in engines:
        runs = [V.dem_run_side(eng, label, path, ops, prot, waited)
                for label, prot, path, waited in futures[eng.name].result()]
        runs[0].variants = runs[1:]
        sides.append(runs[0])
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


def compare_and_write(folder, scene, protocols, options, dtheta, theta_end, models, dem, snaps, t0, extra=None):
    """Every pair compared (each side's uncertainty from its variants), the paper's claims on each
    side, the figures, rows.csv, claims.csv, the report and summary.json in ``folder``."""
    pairs = [(m, d) for d in dem for m in models] + list(itertools.combinations(dem, 2))
    results = [(a, b, *compare_sides(a, b)) for a, b in pairs]
    side_claims = [c for side in models + dem for c in claims(side)]
    figs = F.report_figures(folder, [models[0]] + dem, results, snaps) if dem else {}
    summary = _summary(scene, protocols, options, dtheta, theta_end, models, dem, results, figs,
                       time.perf_counter() - t0)
    summary.update(extra or {}, claims=[c.as_dict() for c in side_claims],
                   variants={s.name: [v.name for v in s.variants] for s in models + dem})
    infra.write_text(folder.record("rows.csv"), rows_csv(results))
    infra.write_text(folder.record("claims.csv"), claims_csv(side_claims))
    if dem:
        infra.write_text(folder.record("report.md"), report_text(scene, protocols, dtheta, models, dem, results, figs,
                                                               summary, side_claims))
    infra.write_json(folder.record("summary.json"), summary)
    return summary, results


def run_compare(scene, engines=(dem_reference.DEFAULT_ENGINE,), theta_end=RUN.theta_end, dtheta=RUN.dtheta,
                out="reports/compare", cache=None, progress=True, protocol=None, options=None,
                rate_factor=SLIDING_RATE_FACTOR, overwrite=False, parallel=True, variants=True, perturbed=2,
                client=None, limits=None, dem_jobs=None):
    """Run everything, write ``out/report.md``, ``out/summary.json``, ``out/rows.csv``,
    ``out/claims.csv`` and the figures. ``engines``: names in ``dem_reference.ENGINES``;
    ``options``: engine name -> its options; ``variants``: also run each side's uncertainty
    variants (``comparisons.variants``; ``perturbed`` runs of the model with perturbed radii);
    ``client``: a Dask client for the model runs (default: one after another); ``limits``: each
    engine's ``dem_reference.RunLimits`` (stall, time limit, checkpoints); ``dem_jobs``: DEM
    processes at once over all the runs (``start_engines``; None: one per engine)."""
    t0 = time.perf_counter()
    cache = Path(cache) if cache is not None else dem_reference.DEFAULT_CACHE
    engines, options, protocols, kw, snaps = plan(scene, engines, theta_end, rate_factor, protocol, options)
    # checked (a user's file where an output goes is refused) and locked before any run
    with OutputFolder(out, "comparisons run", overwrite=overwrite, outputs=REPORT_OUTPUTS) as folder:
        ended = {}  # engine -> when its last run ended: the DEM side's wall time is the latest
        futures = start_engines(scene, engines, protocols, options, cache, progress, parallel, variants,
                                limits, dem_jobs, ended)
        try:
            runs = V.model_runs(scene, kw, dtheta, perturbed, variants)
            all_models = V.model_sides(runs, theta_end, snaps, cache, progress, client)
        except BaseException:
            stop_engines(futures, "the model side failed")
            raise
        t_model = time.perf_counter() - t0
        models = [s for s, r in zip(all_models, runs) if r.compared]
        V.attach_variants(models, [s for s, r in zip(all_models, runs) if not r.compared])
        dem = dem_sides(engines, futures, models[0].ops)
        # the split a user waits for: the model side's wall time against the engines' (issue 24)
        extra = dict(engines_side_by_side=bool(parallel and len(engines) > 1), model_side_seconds=t_model,
                     engines_seconds=max(ended.values()) - t0 if dem and ended else None,
                     each_run_seconds=_each_run_seconds(all_models, dem), dem_jobs=dem_jobs)
        summary, _ = compare_and_write(folder, scene, protocols, options, dtheta, theta_end, models, dem, snaps, t0,
                                       extra)
    return summary


def _each_run_seconds(models, dem) -> list:
    """``[{side, run, seconds, segments, untimed_segments}]``: every run the verdict used, variants
    included, with the time it took when it ran (a cached run keeps its own; a resumed DEM run's
    is summed over its segments, a lower bound if ``untimed_segments`` were killed outright)."""
    out = [dict(side="model", run=m.name, seconds=m.seconds, segments=1, untimed_segments=0) for m in models]
    for d in dem:
        runs = [d] + list(d.variants)
        out += [dict(side=d.info["engine"], run=r.name, seconds=r.seconds, segments=r.info.get("segments", 1),
                     untimed_segments=r.info.get("untimed_segments", 0)) for r in runs]
        # a settling shared by runs (YADE's, dem_reference.yade.settled) is in none of their times
        shared = {}
        for r in runs:
            if r.info.get("settled_from"):
                shared.setdefault(r.info["settled_from"], []).append(r.info.get("settle_seconds") or 0.0)
        out += [dict(side=d.info["engine"], run=f"{d.name}, its settling (shared by {len(v)} run{'s' * (len(v) > 1)})",
                     seconds=v[0],
                     segments=1, untimed_segments=0) for v in shared.values()]
    return out


def _summary(scene, protocols, options, dtheta, theta_end, models, dem, results, figs, seconds):
    comps = []
    for a, b, rows, det in results:
        comps.append(dict(a=a.name, b=b.name, walls_a=a.walls, walls_b=b.walls, **verdict(rows),
                          rows=[r.as_dict() for r in rows]))
    sides = models + dem
    return dict(
        scene=scene.to_dict(), protocols={k: p.to_dict() for k, p in protocols.items()},
        options={k: o.to_dict() for k, o in options.items()}, model_dtheta=dtheta, theta_end=theta_end,
        run_seconds={s.info.get("engine", s.name): s.seconds for s in sides},
        # this request's wait for each engine: a cached run is a few seconds
        dem_waited_seconds={s.info["engine"]: s.info.get("waited_seconds") for s in dem},
        engines={s.info["engine"]: s.info.get("version") for s in dem},
        driving={s.info["engine"]: getattr(dem_reference.ENGINES.get(s.info["engine"]), "driving", "") for s in dem},
        dem_rates={s.info["engine"]: s.info.get("rate") for s in dem},
        onset={s.info.get("engine", s.name): s.onset for s in sides},
        comparisons=comps, figures=figs, total_seconds=seconds,
        machine=dict(python=platform.python_version(), node=platform.node(), cpu=platform.processor()),
        environment=environment(),
    )
