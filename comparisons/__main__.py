"""``python -m comparisons run --engine NAME --L 30 ... --out reports/compare``: the model against
DEM engines on one scene, with a report. Bad input gets one line and exit status 2 before any
model or engine runs; a missing engine is reported the same way."""
import json
import math
import sys
from pathlib import Path

import dem_reference
from dem_reference.limits import add_limit_args, limits_from_args
from dem_reference.options import add_option_args, options_from_args
from dem_reference.process import interrupt_on_sigterm
from linmodel import cliargs, infra
from linmodel.outdir import OutputFolder
from linmodel.scene import SceneError
from linmodel.simulate import check_run

from .driver import SLIDING_RATE_FACTOR, run_compare
from .figures import verdict_figure
from .report import replace_readme_block, summary_label, verdict_markdown
from .sweep import read_table, sweep

PROG = "python -m comparisons"


def engines_from(name: str):
    """'all' -> every registered engine; 'a,b' -> those; each name must be registered."""
    names = list(dem_reference.ENGINES) if name == "all" else [n.strip() for n in name.split(",") if n.strip()]
    bad = [n for n in names if n not in dem_reference.ENGINES]
    if bad or not names:
        raise SceneError(f"--engine must be 'all' or a comma-separated list of {sorted(dem_reference.ENGINES)}, "
                         f"got {name!r}")
    return names


def run_sweep(a) -> int:


    try:
        rows = read_table(a.table)
        if a.workers is not None and a.workers < 1:
            raise SceneError(f"workers must be >= 1, got {a.workers}")
        OutputFolder(a.out, "comparisons sweep", overwrite=a.overwrite, keep=("cache",))  # checks, writes nothing
    except (OSError, SceneError) as e:
        return cliargs.bad_input(PROG, e)
    client = None
    if a.scheduler:
        from distributed import Client  # distributed (Dask) takes a second to import: only a sweep needs it

        client = Client(a.scheduler)
    df = sweep(rows, a.out, client=client, progress=not a.quiet, workers=a.workers, overwrite=a.overwrite)
    failed = df[df["error"].notna()]["row"].nunique() if "error" in df else 0
    print(f"{df['row'].nunique()} scenes, {failed} failed: {a.out}/results.csv, {a.out}/summary.md")
    return 0


def verdicts(folders, out, readme=None) -> int:
    """The verdict figure of several comparisons (figures.verdict_figure)."""


    summaries = {}
    for f in folders:
        label, _, path = f.rpartition("=") if "=" in f else (None, None, f)
        try:
            s = json.loads((Path(path) / "summary.json").read_text())
        except (OSError, ValueError) as e:
            return cliargs.bad_input(PROG, f"{path}: no readable summary.json ({e})")
        summaries[label or summary_label(s)] = s
    verdict_figure(summaries, Path(out))
    print(out)
    if readme:


        infra.write_text(readme, replace_readme_block(Path(readme).read_text(), verdict_markdown(summaries)))
        print(readme)
    return 0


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
    r.add_argument("--ensemble", type=int, default=0,
                   help="round-off ensemble of the model (that many perturbed runs): the late, chaotic measures "
                        "are asserted against max(tolerance, 2 ensemble std)")
    r.add_argument("--serial", action="store_true",
                   help="run the engines one after another (default: side by side, one process each)")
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
        if not 0 <= a.ensemble <= 50:
            raise SceneError(f"ensemble must be in [0, 50] members, got {a.ensemble}")
        options = options_from_args(a, dem_reference.ENGINES, engines)
        limits = limits_from_args(a)
        missing = [dem_reference.get_engine(n).missing() for n in engines if not dem_reference.get_engine(n).available()]
        if missing:
            raise SceneError("; ".join(missing))

        check_run(a.theta_end, a.dtheta, [], "fast", "splu")

        OutputFolder(a.out, "comparisons run", overwrite=a.overwrite)  # checks the place, writes nothing
    except (SceneError, dem_reference.ProtocolError) as e:
        return cliargs.bad_input(PROG, e)
    if a.dry_run:
        print(json.dumps(dict(scene=scene.to_dict(), engines=engines, theta_end=a.theta_end, dtheta=a.dtheta,
                              options={n: o.to_dict() for n, o in options.items()}, out=a.out), indent=1))
        return 0

    try:
        s = run_compare(scene, engines=engines, theta_end=a.theta_end, dtheta=a.dtheta, out=a.out, cache=a.cache,
                        progress=not a.quiet, options=options, rate_factor=a.rate_factor, overwrite=a.overwrite,
                        parallel=not a.serial, ensemble=a.ensemble, limits=limits)
    except dem_reference.ProtocolError as e:
        return cliargs.bad_input(PROG, e)
    except dem_reference.DEMError as e:
        print(f"{PROG}: a DEM run failed: {e}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    for c in s["comparisons"]:
        print(f"{c['a']} vs {c['b']}: {c['passed']}/{c['asserted']} pass")
    print(f"report: {a.out}/report.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
