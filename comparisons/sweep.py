"""Parameter sweeps: a table of scenes, each row's model runs, DEM runs and comparison as Dask
tasks, one tidy results table and the trends as figures.

A table is a CSV (or a yade-batch style whitespace table) with one row per scene and columns
named as the CLI options (``L, mu, kt, alpha0, phig, walls, rotating, kw, theta_end, dtheta,
method, engines, time_limit``; ``engines`` is ``none``, ``yade``, ``liggghts`` or ``yade+liggghts``;
``time_limit`` the seconds each DEM run may take, none by default); missing columns take the
defaults. Every task is cached on disk (model runs by scene and run parameters,
DEM runs in dem_reference's cache), so a rerun recomputes only what is missing; a row that fails
is recorded with its error and the others go on; Dask retries the tasks of a worker that died.

By default the tasks run on a ``LocalCluster`` with one single-threaded worker process per core,
its scheduler (and dashboard, if bokeh is installed) bound to the loopback interface; pass a
``distributed.Client`` (or ``--scheduler ADDRESS``) to use any other cluster, e.g. dask-jobqueue's
``SLURMCluster``.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import os
import time
import uuid
from pathlib import Path

import pandas as pd
from tqdm import tqdm

import dem_reference
import linmodel
from linmodel import cache as cache_mod
from linmodel import infra
from linmodel.outdir import OutputFolder
from linmodel.scene import RUN, Scene, SceneError
from linmodel.simulate import check_run

from . import driver
from . import figures as F
from . import measures as M
from . import variants as V
from .sides import model_side
from .variants import ModelRun, model_entry, run_model

SCENE_COLUMNS = ("L", "mu", "kt", "alpha0", "phig", "walls", "rotating", "kw")
RUN_DEFAULTS = dict(theta_end=RUN.theta_end, dtheta=RUN.dtheta, method="fast", engines="none", variants="yes",
                    time_limit=None)
COLUMNS = SCENE_COLUMNS + tuple(RUN_DEFAULTS)
# how a row runs, not what it computes: kept out of the results and the trends
OPERATIONAL = ("time_limit",)


# --- the table ----------------------------------------------------------------------------------
def _value(name, text):
    text = str(text).strip()
    if name in ("walls", "rotating", "method", "engines", "variants"):
        return text
    if name == "kw":
        return None if text.lower() in ("", "none", "rigid") else float(text)
    if name == "time_limit":
        return None if text.lower() in ("", "none") else float(text)
    if name == "L":
        return int(float(text))
    return float(text)


def read_table(path) -> list[dict]:
    """Rows of a sweep table as dicts of every column (defaults filled in); a row's value that is
    not a number where one belongs becomes that row's ``error``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"sweep table {path} is not UTF-8 text (byte {e.start}): save it as UTF-8 CSV") from None
    except OSError as e:
        raise SceneError(f"sweep table {path}: {e.strerror}") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise SceneError(f"sweep table {path} has no header")
    sep = "," if "," in lines[0] else None  # a yade-batch table is whitespace separated
    rows = list(csv.reader(lines, delimiter=sep)) if sep else [ln.split() for ln in lines]
    header = [h.strip() for h in rows[0]]
    unknown = [h for h in header if h not in COLUMNS and h != "description" and not h.startswith("!")]
    if unknown:
        raise SceneError(f"sweep table {path}: unknown columns {unknown}; allowed {list(COLUMNS)}")
    defaults = {**{k: getattr(Scene(), k) for k in SCENE_COLUMNS}, **RUN_DEFAULTS}
    out = []
    for n, cells in enumerate(rows[1:], start=1):
        row = dict(defaults, index=n, error=None)
        for h, c in zip(header, cells):
            if h in COLUMNS:
                try:
                    row[h] = _value(h, c)
                except ValueError:
                    row["error"] = f"column {h}: {c!r} is not a valid value"
        out.append(row)
    return out


def row_scene(row) -> Scene:
    return Scene(**{k: row[k] for k in SCENE_COLUMNS})


def row_engines(row) -> list:
    e = str(row["engines"]).strip().lower()
    names = [] if e in ("", "none") else e.split("+")
    bad = [n for n in names if n not in dem_reference.ENGINES]
    if bad:
        raise SceneError(f"engines must be none or names from {sorted(dem_reference.ENGINES)} joined by '+', "
                         f"got {row['engines']!r}")
    return names


def row_label(row) -> str:
    return f"row{row['index']:03d}-L{row['L']}-mu{row['mu']:g}-{row['engines'].replace('+', '-')}"


def _key(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


# --- the tasks (plain functions: they run on the workers) -----------------------------------------
def model_task(scene_dict: dict, theta_end, dtheta, method, cache_dir: str) -> dict:
    """One model run into the model cache (``comparisons.variants.run_model``: an intact entry is
    reused, a damaged one rebuilt); its folder."""
    return run_task(ModelRun("model", Scene(**scene_dict), dtheta, method=method), theta_end, str(Path(cache_dir).parent))


def run_task(run, theta_end, cache_dir: str) -> dict:
    """A ``comparisons.variants.ModelRun`` into the cache; its folder, and whether it was there."""
    snaps = [float(t) for t in range(1, int(math.floor(theta_end)) + 1)]
    cached = cache_mod.damage(model_entry(run, theta_end, snaps, cache_dir)) is None
    return dict(path=run_model(run, theta_end, snaps, cache_dir), cached=cached, label=run.label,
                compared=run.compared)


def dem_task(engine: str, scene_dict: dict, protocol_dict: dict, cache_dir: str, options_dict=None,
             label: str = "", time_limit=None) -> dict:
    """One DEM run (dem_reference's cache; a stopped one is resumed by the next sweep); its result
    folder."""
    scene = Scene(**scene_dict)
    d = dict(protocol_dict)
    d["units"] = dem_reference.Units(**d["units"])
    prot = dem_reference.Protocol(**d)
    eng = dem_reference.get_engine(engine)
    opts = eng.make_options(**(options_dict or {}))
    cached = dem_reference.cached_result(eng, scene, prot, opts, cache_dir) is not None
    path = dem_reference.run(eng, scene, prot, opts, cache_dir=cache_dir, progress=False,
                             limits=dem_reference.RunLimits(time_limit=time_limit))
    return dict(path=str(path), cached=cached, engine=engine, label=label or eng.title, protocol=prot.to_dict())


def compare_task(row: dict, models: list, dems: list, out_dir: str) -> dict:
    """A row's comparison from its (cached) runs, each side with its variants: the tidy measure
    rows and the scene's own report in ``out_dir``. Never raises: an upstream failure is this
    row's error."""
    errors = [m["error"] for m in models + dems if "error" in m]
    if errors:
        return dict(row=row, error="; ".join(errors), measures=[])
    try:
        t0 = time.perf_counter()
        scene = row_scene(row)
        engines, options, protocols, kw, snaps = driver.plan(scene, row_engines(row), row["theta_end"])
        sides = [model_side(linmodel.load_run(m["path"]), m["label"]) for m in models]
        msides = [s for s, m in zip(sides, models) if m["compared"]]
        V.attach_variants(msides, [s for s, m in zip(sides, models) if not m["compared"]])
        dsides = []
        for eng in engines:
            runs = [V.dem_run_side(eng, d["label"], d["path"], msides[0].ops, protocols[eng.name], None)
                    for d in dems if d["engine"] == eng.name]
            runs[0].variants = runs[1:]
            dsides.append(runs[0])
        with OutputFolder(out_dir, "comparisons sweep row", overwrite=True) as folder:
            summary, results = driver.compare_and_write(folder, scene, protocols, options, row["dtheta"],
                                                        row["theta_end"], msides, dsides, snaps, t0)
        return dict(row=row, error=None, measures=measures_of(row, msides, results),
                    cached=all(x.get("cached") for x in models + dems))
    except Exception as e:  # a failing row is a result, not the sweep's end
        return dict(row=row, error=f"{type(e).__name__}: {e}", measures=[])


def guarded(fn, *args):
    """``fn(*args)``, or ``{'error': ...}``: a failing task must not stop the rows that do not need it."""
    try:
        return fn(*args)
    except Exception as e:
        return dict(error=f"{fn.__name__}: {type(e).__name__}: {e}")


def measures_of(row, msides, results) -> list:
    """The tidy rows of one scene: the model's own measures, then every compared measure."""

    m = msides[0]
    end = max(m.thetas)
    f = m.at(end)
    lat = m.ops.lat
    own = dict(onset_theta=m.onset, total_slip=M.total_slip(f["dPsi"], m.scene),
               eta_share=M.eta_share(lat, f["dPsi"], m.scene),
               n_slipped=int(M.slipped_set(f["dPsi"], m.scene).sum()),
               zone_depth=M.zone_depth(lat, M.slipped_set(f["dPsi"], m.scene)),
               wall_torque=float(m.history["wall_torque"].iloc[-1]))
    out = [dict(pair=m.name, measure=k, theta=end if k != "onset_theta" else None, value_a=v, value_b=None,
                difference=None, tolerance="model", **{"pass": None}) for k, v in own.items()]
    for a, b, rows, _ in results:
        out += [dict(pair=f"{a.name} vs {b.name}", measure=r.measure, theta=r.theta, value_a=r.a, value_b=r.b,
                     difference=r.diff, tolerance=r.tolerance, **{"pass": r.ok}) for r in rows]
    return out


# --- the sweep -----------------------------------------------------------------------------------
def local_client(workers: int | None = None):
    """A LocalCluster of single-threaded worker processes, everything on the loopback interface."""
    from distributed import (  # distributed (Dask) takes a second to import: only a running sweep needs it
        Client,
        LocalCluster,
    )

    os.environ.update(infra.thread_env(1))  # inherited by the workers: one task is one core
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0", silence_logs=40)
    return Client(cluster)


def submit_row(client, row, cache: Path, out: Path, token: str = ""):
    """The row's tasks: model runs and DEM runs, each side's variants among them (independent),
    then the comparison."""
    scene = row_scene(row)
    engines, options, protocols, kw, _ = driver.plan(scene, row_engines(row), row["theta_end"])
    label = row_label(row)
    with_variants = str(row.get("variants", "yes")).strip().lower() not in ("no", "none", "0", "false")
    runs = [dataclasses.replace(r, method=row["method"])
            for r in V.model_runs(scene, kw, row["dtheta"], variants=with_variants and bool(engines))]
    if not engines:
        runs = runs[:1]
    models = [client.submit(guarded, run_task, r, row["theta_end"], str(cache), key=f"model-{label}-{k}{token}", pure=False)
              for k, r in enumerate(runs)]
    dems = [client.submit(guarded, dem_task, e.name, scene.to_dict(), prot.to_dict(), str(cache / "dem"),
                          opts.to_dict(), run_label, row["time_limit"], key=f"dem-{label}-{e.name}-{k}{token}", pure=False)
            for e in engines
            for k, (run_label, prot, opts) in enumerate(V.engine_runs(e, protocols[e.name], options[e.name],
                                                                       with_variants))]
    cmp = client.submit(compare_task, row, models, dems, str(out / "scenes" / label), key=f"compare-{label}{token}",
                        pure=False)
    return models + dems, cmp


def row_problem(row) -> str | None:
    """Why ``row`` cannot run (its scene, engines or run parameters), or None."""
    try:
        if row["error"]:
            raise SceneError(row["error"])
        row_scene(row), row_engines(row)
        check_run(row["theta_end"], row["dtheta"], [], row["method"], "splu")
        dem_reference.RunLimits(time_limit=row["time_limit"])
    except SceneError as e:
        return str(e)
    return None


def check_rows(rows):
    """SceneError when no row of the table can run (nothing would be computed), naming each one's
    first problem; otherwise the rows that cannot run are recorded as failed rows."""
    problems = [(r["index"], row_problem(r)) for r in rows]
    bad = [(i, why) for i, why in problems if why]
    if rows and len(bad) == len(rows):
        shown = "; ".join(f"row {i}: {why}" for i, why in bad[:3]) + (" ..." if len(bad) > 3 else "")
        raise SceneError(f"no row of the sweep table can run ({shown})")
    if not rows:
        raise SceneError("the sweep table has no rows")


def sweep(table, out, client=None, progress: bool = True, workers: int | None = None, overwrite: bool = False):
    """Run every row of ``table`` (a path or a list of row dicts as ``read_table`` gives), write
    ``out/results.csv``, ``out/summary.md`` and the trend figures; the results as a DataFrame."""
    from distributed import as_completed  # distributed (Dask) takes a second to import: only a running sweep needs it

    rows = read_table(table) if not isinstance(table, list) else table
    check_rows(rows)
    own_client = client is None
    with OutputFolder(out, "comparisons sweep", overwrite=overwrite, keep=("cache",)) as folder:
        cache = folder.record_dir("cache")
        folder.record_dir("scenes")
        (folder.path / "scenes").mkdir(exist_ok=True)
        client = local_client(workers) if own_client else client
        try:
            done, futures = [], {}
            # keys of this sweep alone: a client still holding an earlier sweep's futures under the
            # same keys would hand back their results (cached=False, made before this sweep)
            token = "-" + uuid.uuid4().hex[:8]
            cache_mod.remove_dead_builds(cache)
            for row in rows:
                try:
                    why = row_problem(row)
                    if why:
                        raise SceneError(why)
                    deps, cmp = submit_row(client, row, cache, folder.path, token)
                    futures[cmp] = row
                except Exception as e:
                    done.append(dict(row=row, error=f"{type(e).__name__}: {e}", measures=[]))
            bar = _bar(len(futures), progress)
            for k, fut in enumerate(as_completed(list(futures)), start=1):
                done.append(fut.result())
                bar.update(1, failed=sum(1 for d in done if d["error"]), running=len(futures) - k)
            bar.close()
        finally:
            if own_client:
                cluster = client.cluster
                client.close()
                cluster.close()
        done.sort(key=lambda d: d["row"]["index"])
        table_df = results_frame(done)
        infra.write_csv(folder.record("results.csv"), table_df, inputs=COLUMNS)
        figs = trend_figures_of(table_df, folder.record)
        infra.write_text(folder.record("summary.md"), summary_text(done, figs, table_df))
    return table_df


class _bar:
    """One bar over the sweep's rows: done, running, failed, ETA."""

    def __init__(self, total, enabled):

        self.t = tqdm(total=total, desc="sweep", unit="scene", disable=not enabled)

    def update(self, n, failed, running):
        self.t.set_postfix(running=running, failed=failed, refresh=False)
        self.t.update(n)

    def close(self):
        self.t.close()


def results_frame(done) -> pd.DataFrame:
    """The tidy table: a line per scene and measure, the scene's parameters in front; a failed
    scene has one line with its error."""
    lines = []
    for d in done:
        params = {k: d["row"][k] for k in COLUMNS if k not in OPERATIONAL}
        params.update(row=d["row"]["index"], cached=d.get("cached"))
        if d["error"]:
            lines.append(dict(params, error=d["error"]))
            continue
        lines += [dict(params, **m, error=None) for m in d["measures"]]
    return pd.DataFrame(lines)


def varying(rows) -> list:
    """The columns that change between rows (the axes of the trend figures)."""
    return [c for c in COLUMNS if len({str(r.get(c)) for r in rows}) > 1 and c not in ("engines", "method", *OPERATIONAL)]


def fixed_parameters(rows, swept) -> str:
    """The parameters every row shares, as ``name = value`` (a trend figure's conditions); how a
    row ran (``OPERATIONAL``) is no condition of its results."""
    def text(c, v):
        if v is None:
            return "rigid" if c == "kw" else "none"  # kw None is the paper's rigid wall
        return f"{v:g}" if isinstance(v, float) else str(v)
    shown = [c for c in COLUMNS if c not in swept and c != "variants" and c not in OPERATIONAL and c in rows[0]]
    return ", ".join(f"{c} = {text(c, rows[0][c])}" for c in shown)


def frame_rows(df) -> list:
    """The scene rows of a results table (``results_frame``, or its results.csv read back): one
    dict of its parameter columns per row, an empty cell as None."""
    params = [c for c in COLUMNS if c in df.columns]
    first = df.drop_duplicates("row").sort_values("row")
    return [{c: (None if pd.isna(v) else v) for c, v in zip(params, r)} for r in first[params].itertuples(index=False)]


def trend_figures_of(df, path_of) -> dict:
    """The trend figures of a results table, ``path_of(name)`` where each goes; name -> file."""
    ok = df[df["error"].isna()] if "error" in df else df
    rows = frame_rows(ok)
    if not rows:
        return {}
    swept = varying(rows)
    return F.trend_figures(path_of, df, swept, fixed_parameters(rows, swept))


def redraw_trends(out) -> dict:
    """The trend figures of the finished sweep in ``out`` drawn again from its results.csv (after
    a change of the figures; nothing is run)."""
    out = Path(out)
    return trend_figures_of(pd.read_csv(out / "results.csv"), lambda name: out / name)


def summary_text(done, figs, df) -> str:
    n_bad = sum(1 for d in done if d["error"])
    lines = [f"# Sweep of {len(done)} scenes", "", f"{len(done) - n_bad} finished, {n_bad} failed; every measure of "
             "every scene is in [results.csv](results.csv), each scene's own report in `scenes/`.", ""]
    if n_bad:
        lines += ["## Failed rows", "", "| row | error |", "|---|---|"]
        lines += [f"| {d['row']['index']} | {str(d['error']).replace('|', '/')[:300]} |" for d in done if d["error"]]
        lines.append("")
    for p, name in figs.items():
        lines += [f"## Against {p}", "", f"![trends against {p}]({name})", ""]
    return "\n".join(lines)
