"""Command line of dem_reference: run a DEM engine on a scene, or write its input files.

    python -m dem_reference run --engine NAME --L 10 --theta-end 3 --out DIR
    python -m dem_reference write-script --L 10 --out DIR      (one subcommand per engine: its input files)
    python -m dem_reference engines                            (which engines are installed)

Bad input gets one line naming the parameter, exit status 2, before any engine starts.
"""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from linmodel import cliargs, infra
from linmodel.memory import check_memory
from linmodel.outdir import OutputFolder
from linmodel.scene import SceneError

from . import (
    DEFAULT_CACHE,
    DEFAULT_ENGINE,
    ENGINES,
    DEMError,
    Protocol,
    ProtocolError,
    default_protocol,
    get_engine,
    load,
    run,
)
from .engine import check_request
from .fileformat import ResultError
from .limits import add_limit_args, limits_from_args
from .options import add_option_args, options_from_args
from .paraview import write_series
from .process import INTERRUPTED, RunStopped, interrupt_on_sigterm

PROG = "python -m dem_reference"


def _protocol_args(p):
    d = Protocol()
    p.add_argument("--theta-end", type=float, default=d.theta_end, help="last wall angle theta")
    p.add_argument("--snapshots", type=cliargs.float_list, default=None,
                   help="comma-separated thetas with full snapshots (default: the protocol's, up to theta-end)")
    p.add_argument("--rate", type=float, default=None,
                   help="wall rate where contacts slide, rad per time unit (default: the protocol's for this L)")
    p.add_argument("--rate-elastic", type=float, default=None,
                   help="faster wall rate while every contact is far from its Coulomb limit (engines with a "
                        "state-driven wall)")
    p.add_argument("--history-dtheta", type=float, default=d.history_dtheta, help="theta between history rows")
    p.add_argument("--history-fine", type=cliargs.float_list, default=None, metavar="FROM,TO,PER",
                   help="between the multiples FROM and TO of --history-dtheta a history row every "
                        "history-dtheta / PER (where a contact's onset is to be read off closely)")
    p.add_argument("--include-diagonal", action="store_true", help="keep the (i+1,j)-(i,j+1) contacts")


def _parser():
    ap = cliargs.ArgumentParser(prog=PROG, description=__doc__)
    cliargs.add_version(ap)
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=cliargs.ArgumentParser)
    r = sub.add_parser("run", help="run an engine on a scene (cached) and print a summary")
    r.add_argument("--engine", choices=sorted(ENGINES), default=DEFAULT_ENGINE, help="which DEM engine")
    cliargs.add_scene_args(r)
    _protocol_args(r)
    r.add_argument("--dry-run", action="store_true", help="check the request and print what would run, run nothing")
    add_option_args(r, ENGINES)
    r.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="cache of DEM results (env DEM_CACHE)")
    add_limit_args(r)
    r.add_argument("--force", action="store_true", help="rerun even if cached, and start afresh instead of resuming")
    r.add_argument("--out", type=Path, default=None, help="also copy the result here (a new or empty folder)")
    r.add_argument("--overwrite", action="store_true", help="copy into a folder that holds other files")
    for eng in ENGINES.values():
        w = sub.add_parser(eng.write_command, help=f"write the {eng.title} input files into a folder")
        w.set_defaults(engine=eng.name)
        cliargs.add_scene_args(w)
        _protocol_args(w)
        add_option_args(w, ENGINES, only=eng.name)
        w.add_argument("--out", type=Path, required=True, help="folder for the input files")
        w.add_argument("--overwrite", action="store_true", help="write into a folder that holds other files")
    pv = sub.add_parser("paraview", help="a finished run (a result folder) as a ParaView series (.pvd + .vtu)")
    pv.add_argument("result", type=Path, help="the result folder (printed by run, or a copy made with --out)")
    pv.add_argument("--out", type=Path, required=True, help="folder for run.pvd and one folder per snapshot")
    pv.add_argument("--overwrite", action="store_true", help="write into a folder that holds other files")
    sub.add_parser("engines", help="the registered engines and whether they are installed")
    i = sub.add_parser("install", help="install missing engines from Debian's packages (apt-get, as root)")
    i.add_argument("--engine", default=DEFAULT_ENGINE, help=f"'all' or a comma-separated list of {sorted(ENGINES)}")
    return ap


def install(names) -> int:
    """apt-get install the packages of each engine that is not available (only then)."""

    missing = [e for e in (get_engine(n) for n in names) if not e.fully_installed()]
    if not missing:
        return 0
    pkgs = sorted({p for e in missing for p in e.packages})
    print(f"{PROG}: installing {' '.join(pkgs)} for {', '.join(e.title for e in missing)}", file=sys.stderr)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    for cmd in (["apt-get", "update"], ["apt-get", "install", "-y", *pkgs]):
        if subprocess.run(cmd, env=env).returncode != 0:
            print(f"{PROG}: {' '.join(cmd)} failed", file=sys.stderr)
            return cliargs.EXIT_FAILED
    still = [e.title for e in missing if not e.available()]
    if still:
        print(f"{PROG}: still not available after the install: {', '.join(still)}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    return 0


def copy_result(path: Path, folder: OutputFolder):
    """Every file of the result ``path`` into ``folder``, each written whole under a temporary name
    and renamed; after a failure (a full disk) none of them stays."""
    tops = []
    try:
        for p in sorted(path.rglob("*")):
            if p.is_file():
                rel = p.relative_to(path)
                if rel.parts[0] not in tops:
                    tops.append(rel.parts[0])
                with open(p, "rb") as src:
                    infra.atomic_write(folder.record(str(rel)), lambda fh: shutil.copyfileobj(src, fh))
    except OSError:
        for top in tops:
            dest = folder.path / top
            shutil.rmtree(dest, ignore_errors=True) if dest.is_dir() else dest.unlink(missing_ok=True)
        raise


def _request(a):
    scene = cliargs.scene_from_args(a)
    kw = dict(theta_end=a.theta_end, include_diagonal=a.include_diagonal, history_dtheta=a.history_dtheta)
    kw["snapshots"] = (tuple(a.snapshots) if a.snapshots is not None
                       else tuple(t for t in Protocol().snapshots if t <= a.theta_end))
    for name in ("rate", "rate_elastic"):
        if getattr(a, name) is not None:
            kw[name] = getattr(a, name)
    if a.history_fine is not None:
        kw["history_fine"] = tuple(a.history_fine)
    engine = get_engine(a.engine)
    options = options_from_args(a, ENGINES, [engine.name])[engine.name]
    check_memory(scene)  # every engine's run starts from the model's frictionless state
    protocol = default_protocol(scene, **kw)
    check_request(engine, scene, protocol, options)
    return engine, scene, protocol, options


@cliargs.entry_point(PROG)
def main(argv=None) -> int:
    interrupt_on_sigterm()
    a = _parser().parse_args(argv)
    if a.cmd == "install":
        names = list(ENGINES) if a.engine == "all" else [n.strip() for n in a.engine.split(",") if n.strip()]
        bad = [n for n in names if n not in ENGINES]
        if bad or not names:
            return cliargs.bad_input(PROG, f"--engine must be 'all' or names from {sorted(ENGINES)}, got {a.engine!r}")
        return install(names)
    if a.cmd == "paraview":

        try:
            print(write_series(load(a.result), a.out, overwrite=a.overwrite))
        except (SceneError, ResultError) as e:
            return cliargs.bad_input(PROG, e)
        return 0
    if a.cmd == "engines":
        for e in ENGINES.values():
            print(f"{e.name:10s} {'installed' if e.available() else 'missing: ' + e.missing()}")
        return 0
    try:
        engine, scene, protocol, options = _request(a)
        limits = limits_from_args(a) if a.cmd == "run" else None
        folder = None
        if a.out is not None:
            # a run copies the result's files (names known once it ran); the writers know theirs now
            names = [] if a.cmd == "run" else list(engine.inputs(scene, protocol, options))
            folder = OutputFolder(a.out, f"dem_reference {a.cmd}", overwrite=a.overwrite, outputs=names)
            cache = Path(getattr(a, "cache", a.out)).resolve()
            out = Path(a.out).resolve()
            if a.cmd == "run" and (out == cache or out in cache.parents or cache in out.parents):
                raise ProtocolError(f"--out {a.out} and --cache {a.cache} must not contain each other")
        if a.cmd != "run":
            with folder:
                for name in engine.inputs(scene, protocol, options):
                    folder.record(name)
                print(engine.write_inputs(scene, protocol, options, folder.path))
            return 0
        if a.dry_run:
            print(json.dumps(dict(engine=engine.name, scene=scene.to_dict(), protocol=protocol.to_dict(),
                                  options=options.to_dict(), inputs=list(engine.inputs(scene, protocol, options)),
                                  limits=dataclasses.asdict(limits)), indent=1))
            return 0
        if not engine.available():
            raise ProtocolError(engine.missing())
    except (SceneError, ProtocolError) as e:
        return cliargs.bad_input(PROG, e)
    try:
        path = run(engine, scene, protocol, options, a.cache, force=a.force, limits=limits)
    except (DEMError, ResultError, OSError) as e:
        if isinstance(e, RunStopped) and e.reason == INTERRUPTED:  # Ctrl-C: kept, and exit 130 as everywhere
            print(f"{PROG}: {str(e).splitlines()[0]}", file=sys.stderr)
            return cliargs.EXIT_INTERRUPTED
        print(f"{PROG}: {engine.name} failed: {e}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    try:
        if folder is not None:
            with folder:
                copy_result(path, folder)
            path = folder.path
        r = load(path)
    except ResultError as e:
        print(f"{PROG}: {engine.name} failed: {e}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    except OSError as e:
        print(f"{PROG}: could not copy the result to {a.out}: {e.strerror or e} (it stays in {path})", file=sys.stderr)
        return cliargs.EXIT_FAILED
    print(json.dumps({"engine": engine.name, "path": str(path), "onset_theta": r.onset(),
                      "wall_seconds": r.meta.get("wall_seconds"), "settle_seconds": r.meta.get("settle_seconds"),
                      "rotation_iterations": r.meta.get("rotation_iterations")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
