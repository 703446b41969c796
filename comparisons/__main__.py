"""``python -m comparisons run --engine NAME --L 30 ... --out reports/compare``: the model against
DEM engines on one scene, with a report. Bad input gets one line and exit status 2 before any
model or engine runs; a missing engine is reported the same way."""
import json
import math
import os
import re
import sys
from pathlib import Path

import dem_reference
from dem_reference.limits import add_limit_args, limits_from_args
from dem_reference.options import add_option_args, options_from_args
from dem_reference.process import interrupt_on_sigterm
from linmodel import cliargs, infra
from linmodel.memory import check_memory
from linmodel.outdir import OutputFolder
from linmodel.scene import SceneError
from linmodel.simulate import check_run
from linmodel.solver import SolverError

from .driver import REPORT_OUTPUTS, SLIDING_RATE_FACTOR, check_dem_jobs, run_compare
from .figures import verdict_figure
from .report import README_BEGIN, README_END, folder_label, readme_block, replace_readme_block
from .sweep import check_rows, local_client, read_table, sweep
from .variants import DIRECTION_PERTURBATION

PROG = "python -m comparisons"
SCHEDULER_RE = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://\S+$|^[\w.\-]+:\d+$")


def engines_from(name: str):
    """'all' -> every registered engine; 'a,b' -> those; each name must be registered."""
    names = list(dem_reference.ENGINES) if name == "all" else [n.strip() for n in name.split(",") if n.strip()]
    bad = [n for n in names if n not in dem_reference.ENGINES]
    if bad or not names:
        raise SceneError(f"--engine must be 'all' or a comma-separated list of {sorted(dem_reference.ENGINES)}, "
                         f"got {name!r}")
    return names


def model_client(workers: int, scheduler: str | None):
    """A Dask client for the model runs of a comparison, or None to run them in this process."""
    if scheduler:
        from distributed import Client  # distributed (Dask) takes a second to import: only parallel runs need it

        return Client(scheduler, timeout=10)
    return local_client(workers) if workers > 1 else None


def close_client(client):
    if client is None:
        return
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()


def run_sweep(a) -> int:


    try:
        rows = read_table(a.table)
        if a.workers is not None and a.workers < 1:
            raise SceneError(f"workers must be >= 1, got {a.workers}")
        OutputFolder(a.out, "comparisons sweep", overwrite=a.overwrite, keep=("cache",))  # checks, writes nothing
        check_rows(rows)
        if a.scheduler is not None and not SCHEDULER_RE.match(a.scheduler):
            raise SceneError(f"--scheduler must be a Dask scheduler address such as tcp://HOST:PORT, got "
                             f"{a.scheduler!r}")
    except (OSError, SceneError) as e:
        return cliargs.bad_input(PROG, e)
    client = None
    if a.scheduler:
        from distributed import Client  # distributed (Dask) takes a second to import: only a sweep needs it

        try:
            client = Client(a.scheduler, timeout=a.scheduler_timeout)
        except (OSError, TimeoutError, ValueError) as e:
            print(f"{PROG}: no Dask scheduler answers at {a.scheduler} ({type(e).__name__}: {e})", file=sys.stderr)
            return cliargs.EXIT_FAILED
    try:
        df = sweep(rows, a.out, client=client, progress=not a.quiet, workers=a.workers, overwrite=a.overwrite)
    except SceneError as e:
        return cliargs.bad_input(PROG, e)
    failed = df[df["error"].notna()]["row"].nunique() if "error" in df else 0
    print(f"{df['row'].nunique()} scenes, {failed} failed: {a.out}/results.csv, {a.out}/summary.md")
    if failed:
        print(f"{PROG}: {failed} of {df['row'].nunique()} scenes failed (their errors are in results.csv)",
              file=sys.stderr)
        return cliargs.EXIT_FAILED
    return 0


FIGURE_FORMATS = (".png", ".pdf", ".svg")


def _verdict_inputs(folders, out, readme):
    """The summaries by label, checked: SceneError naming the argument that cannot be used."""
    summaries = {}
    for f in folders:
        label, _, path = f.rpartition("=") if "=" in f else (None, None, f)
        if label is not None and not label.strip():
            raise SceneError(f"{f!r}: LABEL=FOLDER needs a label before '='")
        try:
            s = json.loads((Path(path) / "summary.json").read_text())
        except (OSError, ValueError) as e:
            raise SceneError(f"{path}: no readable summary.json ({e})") from None
        if not (isinstance(s, dict) and isinstance(s.get("comparisons"), list) and isinstance(s.get("scene"), dict)):
            raise SceneError(f"{path}/summary.json is not a comparison's summary (python -m comparisons run writes one)")
        key = label or folder_label(path, s)
        if key in summaries:
            raise SceneError(f"two folders would be labelled {key!r}: give one a label as LABEL={path}")
        summaries[key] = s
    o = Path(out)
    if o.suffix.lower() not in FIGURE_FORMATS:
        raise SceneError(f"--out must end in one of {', '.join(FIGURE_FORMATS)}, got {out!r}")
    if o.is_dir() or not o.parent.is_dir() or not os.access(o.parent, os.W_OK):
        raise SceneError(f"--out {out}: not a file in a writable folder")
    text = None
    if readme:
        try:
            text = Path(readme).read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError(f"--readme {readme}: {getattr(e, 'strerror', None) or e}") from None
        if README_BEGIN not in text or README_END not in text:
            raise SceneError(f"--readme {readme} has no verdict block (the lines {README_BEGIN!r} ... {README_END!r})")
    return summaries, text


def verdicts(folders, out, readme=None) -> int:
    """The verdict figure of several comparisons (figures.verdict_figure), and the README's table."""
    try:
        summaries, text = _verdict_inputs(folders, out, readme)
    except SceneError as e:
        return cliargs.bad_input(PROG, e)
    verdict_figure(summaries, Path(out))
    print(out)
    if readme:
        infra.write_text(readme, replace_readme_block(text, readme_block(summaries)))
        print(readme)
    return 0


@cliargs.entry_point(PROG)
def main(argv=None) -> int:
    interrupt_on_sigterm()
    p = cliargs.ArgumentParser(prog=PROG, description=__doc__)
    cliargs.add_version(p)
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=cliargs.ArgumentParser)
    r = sub.add_parser("run", help="model against DEM on one scene, with a report")
    cliargs.add_scene_args(r)
    r.add_argument("--engine", default=dem_reference.DEFAULT_ENGINE,
                   help=f"'all' or a comma-separated list of {sorted(dem_reference.ENGINES)}")
    cliargs.add_run_args(r)
    r.add_argument("--out", default="reports/compare", help="folder for report.md, summary.json, figures")
    r.add_argument("--overwrite", action="store_true",
                   help="write into a folder that holds other files (only the project's own files are replaced)")
    r.add_argument("--cache", default=str(dem_reference.DEFAULT_CACHE),
                   help="cache of DEM results (environment variable DEM_CACHE)")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument("--perturbed", "--ensemble", dest="perturbed", type=int, default=2,
                   help="model runs with every contact's line turned at random by "
                        f"{DIRECTION_PERTURBATION:g} rad, among the variants that measure the model's uncertainty")
    r.add_argument("--model-workers", type=int, default=1,
                   help="model runs at once (the compared sides and their variants), as tasks on a local Dask "
                        "cluster of this many single-threaded workers; 1: one after another in this process. The "
                        "engines keep one core each: on a machine with C cores and E engines, C - E is what is left")
    r.add_argument("--scheduler", default=None, help="run the model tasks on this Dask scheduler instead")
    r.add_argument("--no-variants", action="store_true",
                   help="run no variants: every side's uncertainty is then not measured (u = 0), the targets alone "
                        "decide")
    r.add_argument("--serial", action="store_true",
                   help="run the engines one after another (default: side by side, one process each)")
    r.add_argument("--dem-jobs", type=int, default=None,
                   help="DEM processes at once over every engine's runs and variants (default: one per engine, "
                        "its runs one after another); more needs as many free cores")
    r.add_argument("--dry-run", action="store_true", help="check the request and print what would run, run nothing")
    add_option_args(r, dem_reference.ENGINES)
    add_limit_args(r)
    r.add_argument("--rate-factor", type=float, default=SLIDING_RATE_FACTOR,
                   help="DEM wall rate where contacts slide, as a fraction of dem_reference's default "
                        "(default: each engine's own choice; engines that need their own rate keep it)")
    w = sub.add_parser("sweep", help="a table of scenes (CSV or whitespace table) as Dask tasks, one results table")
    names = sorted(dem_reference.ENGINES)
    w.add_argument("table", help="one row per scene; columns named as the options: L, mu, kt, alpha0, phig, walls, "
                                 "rotating, kw, theta_end, dtheta, method, engines (none, "
                                 f"{', '.join(names)}, or names joined by +), time_limit (seconds each DEM run "
                                 "may take; none)")
    w.add_argument("--out", required=True, help="folder for results.csv, summary.md, the figures and scenes/")
    w.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a local cluster)")
    w.add_argument("--scheduler-timeout", type=float, default=10.0, help="seconds to wait for that scheduler")
    w.add_argument("--workers", type=int, default=None, help="local cluster: worker processes (default: one per core)")
    w.add_argument("--overwrite", action="store_true", help="write into a folder that holds other files")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    v = sub.add_parser("verdicts", help="one figure of the verdicts of several comparison folders")
    v.add_argument("folders", nargs="+", help="comparison output folders (with summary.json), or LABEL=FOLDER")
    v.add_argument("--out", required=True, help="the PNG file to write")
    v.add_argument("--readme", default=None, help="also rewrite the verdict table in this README")
    a = p.parse_args(argv)
    if a.cmd == "verdicts":
        return verdicts(a.folders, a.out, a.readme)
    if a.cmd == "sweep":
        return run_sweep(a)
    try:
        engines = engines_from(a.engine)
        scene = cliargs.scene_from_args(a)
        if not (math.isfinite(a.theta_end) and 1 <= a.theta_end < 1e4):
            raise SceneError(f"theta_end must be in [1, 1e4), got {a.theta_end}")
        if a.rate_factor is not None and not (math.isfinite(a.rate_factor) and 0 < a.rate_factor <= 100):
            raise SceneError(f"rate_factor must be in (0, 100], got {a.rate_factor}")
        if not 0 <= a.perturbed <= 50:
            raise SceneError(f"perturbed must be in [0, 50] runs, got {a.perturbed}")
        if not 1 <= a.model_workers <= 64:
            raise SceneError(f"model_workers must be in [1, 64], got {a.model_workers}")
        if a.scheduler is not None and not SCHEDULER_RE.match(a.scheduler):
            raise SceneError(f"--scheduler must be a Dask scheduler address such as tcp://HOST:PORT, got "
                             f"{a.scheduler!r}")
        options = options_from_args(a, dem_reference.ENGINES, engines)
        limits = limits_from_args(a)
        check_dem_jobs(a.dem_jobs)
        missing = [dem_reference.get_engine(n).missing() for n in engines if not dem_reference.get_engine(n).available()]
        if missing:
            raise SceneError("; ".join(missing))

        check_run(a.theta_end, a.dtheta, [], "fast", "splu")
        check_memory(scene)

        OutputFolder(a.out, "comparisons run", overwrite=a.overwrite, outputs=REPORT_OUTPUTS)  # checks, writes nothing
    except (SceneError, dem_reference.ProtocolError) as e:
        return cliargs.bad_input(PROG, e)
    if a.dry_run:
        print(json.dumps(dict(scene=scene.to_dict(), engines=engines, theta_end=a.theta_end, dtheta=a.dtheta,
                              options={n: o.to_dict() for n, o in options.items()}, out=a.out), indent=1))
        return 0
    client = None
    try:
        client = model_client(a.model_workers, a.scheduler)
        s = run_compare(scene, engines=engines, theta_end=a.theta_end, dtheta=a.dtheta, out=a.out, cache=a.cache,
                        progress=not a.quiet, options=options, rate_factor=a.rate_factor, overwrite=a.overwrite,
                        parallel=not a.serial, variants=not a.no_variants, perturbed=a.perturbed, client=client,
                        limits=limits, dem_jobs=a.dem_jobs)
    except SceneError as e:  # a protocol, an engine's option, the output folder (taken by another run)
        return cliargs.bad_input(PROG, e)
    except dem_reference.DEMError as e:
        print(f"{PROG}: a DEM run failed: {e}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    except SolverError as e:
        print(f"{PROG}: the model stopped: {e}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    except (OSError, TimeoutError) as e:  # a scheduler that does not answer
        print(f"{PROG}: no Dask scheduler answers at {a.scheduler} ({type(e).__name__}: {e})", file=sys.stderr)
        return cliargs.EXIT_FAILED
    finally:
        close_client(client)
    for c in s["comparisons"]:
        print(f"{c['a']} vs {c['b']}: {c['passed']}/{c['asserted']} pass")
    print(f"report: {a.out}/report.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
