"""The engine interface, and the one ``run`` every engine goes through.

An engine (``dem_reference.yade``, ``dem_reference.liggghts``) declares its name, whether it is
installed, its own options, how a scene and a protocol become input files, the command that
runs them, and how its raw output becomes the shared result (``fileformat``, via ``frames``).
``run`` does the rest once for all: the cache, the work directory, the wall-time limit, the
failure checks, progress, and publishing only complete results.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

from linmodel import infra
from linmodel.provenance import environment
from linmodel.scene import Scene

from . import fileformat, frames
from . import fileformat as ff
from .frames import FrameError
from .options import EngineOptions, make_options
from .process import DEMError, execute
from .protocol import Protocol

DEFAULT_CACHE = Path(os.environ.get("DEM_CACHE", Path.home() / ".cache" / "kitsunezaki-dem"))


class Engine:
    """What one DEM engine has to say; subclasses fill in the class attributes and methods."""

    name = ""            # registry key and cache prefix, e.g. "yade"
    title = ""           # in reports, e.g. "YADE"
    packages = ()        # Debian packages that provide it
    write_command = ""   # the CLI subcommand that writes its inputs, e.g. "write-script"
    Options = EngineOptions  # the engine's own options (a subclass, dem_reference.options)
    progress_prefixes = ()
    error_prefixes = ()
    markers = {}         # name -> line prefix, timed by ``process.execute``

    def available(self) -> bool:
        raise NotImplementedError

    def fully_installed(self) -> bool:
        """Everything of ``packages`` is there (optional parts included, e.g. mpirun)."""
        return self.available()

    def missing(self) -> str:
        """Why the engine cannot run here, and how to install it."""
        return f"{self.title} is not installed: apt-get install -y {' '.join(self.packages)}"

    def check(self, scene: Scene, protocol: Protocol, options) -> None:
        """RequestError for what this engine cannot represent (before anything is written)."""

    def inputs(self, scene: Scene, protocol: Protocol, options) -> dict:
        """File name -> text of every input file; the first is the one ``command`` runs."""
        raise NotImplementedError

    def command(self, work: Path, options) -> list:
        raise NotImplementedError

    def env(self, options) -> dict:
        return {}

    def cache_tag(self, options) -> str:
        """Part of the result directory's name besides the scene size (e.g. process count)."""
        return ""

    def collect(self, work: Path, scene: Scene, protocol: Protocol, options, info: dict) -> dict:
        """Turn the raw output in ``work`` into the shared result; the meta to write."""
        raise NotImplementedError

    def comparison_protocol(self, base: Protocol, rate_factor: float | None, scene: Scene | None = None) -> Protocol:
        """The protocol ``make compare`` runs this engine with on ``scene``: ``base``
        (dem_reference's default for the scene) with the wall rate where contacts slide set to
        ``rate_factor`` of its rate (None: the base rate). An engine whose accuracy needs
        otherwise says so by overriding this."""
        return base.replace(rate=(1.0 if rate_factor is None else rate_factor) * base.rate)

    def uncertainty_variants(self, protocol: Protocol, options) -> list:
        """``[(label, protocol, options)]``: runs of the same scene that are physically equivalent
        to ``(protocol, options)``, whose spread is this engine's uncertainty in a comparison.
        Every engine: half the wall rate (a quasi-static result must not depend on it)."""
        half = protocol.replace(rate=0.5 * protocol.rate,
                                rate_elastic=None if protocol.rate_elastic is None else 0.5 * protocol.rate_elastic)
        return [("half the rate", half, options)]

    def make_options(self, **given):
        """The engine's options from keyword values (None: the default); RequestError for an
        option this engine does not have."""
        return make_options(self, **given)

    def version(self) -> str:

        pkg = self.packages[0]
        try:
            out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", pkg], capture_output=True, text=True,
                                 timeout=20)
            return f"{pkg} {out.stdout.strip()}" if out.returncode == 0 else f"{pkg} (version unknown)"
        except Exception:
            return f"{pkg} (version unknown)"

    def write_inputs(self, scene: Scene, protocol: Protocol, options, directory) -> Path:
        """Write the input files into ``directory`` (each file atomically); the main file."""
        self.check(scene, protocol, options)
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        files = self.inputs(scene, protocol, options)
        for name, text in files.items():
            infra.write_text(d / name, text)
        return d / next(iter(files))


def code_digest(engine: Engine) -> str:
    """Hash of the code that turns the engine's raw output into the result (the engine's module,
    frames, fileformat): a change there must not reuse results made by the old code."""


    h = hashlib.sha256()
    for mod in (inspect.getmodule(type(engine)), frames, fileformat):
        h.update(Path(inspect.getfile(mod)).read_bytes())
    return h.hexdigest()[:16]


def run_key(engine: Engine, scene: Scene, protocol: Protocol, options, files: dict) -> str:
    """Hash of everything that determines the result: any change gives a new cache entry."""
    blob = json.dumps({"engine": engine.name, "scene": scene.to_dict(), "protocol": protocol.to_dict(),
                       "options": options.to_dict(), "inputs": files, "code": code_digest(engine)},
                      sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def result_dir(engine: Engine, scene: Scene, protocol: Protocol, options=None, cache_dir=None,
               files: dict | None = None) -> Path:
    options = options if options is not None else engine.Options()
    files = files if files is not None else engine.inputs(scene, protocol, options)
    # absolute: the engine runs in its own working directory, so a relative cache would dangle
    cache_dir = (Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE).resolve()
    tag = engine.cache_tag(options)
    return cache_dir / f"{engine.name}-L{scene.L}{'-' + tag if tag else ''}-{run_key(engine, scene, protocol, options, files)}"


def check_complete(path: Path, protocol: Protocol) -> dict:
    """The meta of a complete, undamaged result, else ``fileformat.ResultError``."""
    ff.check_manifest(path)
    return ff.check_result(path, protocol.snapshot_thetas(), protocol.theta_end)


def cached_result(engine: Engine, scene: Scene, protocol: Protocol, options=None, cache_dir=None) -> Path | None:
    """The directory of a complete earlier run of exactly this request, else None."""
    path = result_dir(engine, scene, protocol, options, cache_dir)
    try:
        check_complete(path, protocol)
    except ff.ResultError:
        return None
    return path


def finish(engine: Engine, work: Path, scene: Scene, protocol: Protocol, options, info: dict) -> dict:
    """Turn an engine's raw output in ``work`` into the shared result, checked and with its
    manifest (also for output of a run made by hand, e.g. with the stock YADE launcher)."""
    try:
        meta = engine.collect(Path(work), scene, protocol, options, info)
        meta.setdefault("run_id", uuid.uuid4().hex)
        meta.update(status="done", engine=engine.name, wall_seconds=info.get("seconds"),
                    options=options.to_dict(), engine_version=engine.version(), environment=environment())
        ff.write_json(Path(work) / ff.META, meta)
        ff.check_result(work, protocol.snapshot_thetas(), protocol.theta_end)
    except (FrameError, ff.ResultError, OSError, KeyError, ValueError) as e:
        raise DEMError(f"{engine.title} output in {work} is not a complete run: {e}") from None
    ff.write_manifest(work)
    return meta


def _say(progress, engine, msg):
    if progress:
        print(f"[{engine.name}] {msg}", file=sys.stderr, flush=True)


def run(engine: Engine, scene: Scene, protocol: Protocol | None = None, options=None, cache_dir=None, *,
        progress: bool = True, force: bool = False) -> Path:
    """Run (or reuse) ``engine`` on ``scene`` under ``protocol``; the result directory."""
    protocol = protocol or Protocol()
    options = options if options is not None else engine.Options()
    if not engine.available():
        raise DEMError(engine.missing())
    engine.check(scene, protocol, options)
    files = engine.inputs(scene, protocol, options)
    final = result_dir(engine, scene, protocol, options, cache_dir, files)
    if final.exists() and not force:
        try:
            check_complete(final, protocol)
            _say(progress, engine, f"cached: {final}")
            return final
        except ff.ResultError as e:
            _say(True, engine, f"cached result damaged, rebuilding: {e}")
    final.parent.mkdir(parents=True, exist_ok=True)
    for stale in final.parent.glob(final.name + ".running-*"):
        pid = stale.name.rsplit("-", 1)[-1]
        if not (pid.isdigit() and Path(f"/proc/{pid}").exists()):
            shutil.rmtree(stale, ignore_errors=True)  # left by a killed run
    work = final.with_name(final.name + f".running-{os.getpid()}")
    if work.exists():
        shutil.rmtree(work)
    engine.write_inputs(scene, protocol, options, work)
    (work / "request.json").write_text(json.dumps(
        {"engine": engine.name, "scene": scene.to_dict(), "protocol": protocol.to_dict(),
         "options": options.to_dict(), "key": final.name.rsplit("-", 1)[-1]}, indent=1, sort_keys=True))
    info = execute(engine.command(work, options), work, label=engine.name, wall_time_limit=protocol.wall_time_limit,
                   env=engine.env(options), progress=progress, progress_prefixes=engine.progress_prefixes,
                   error_prefixes=engine.error_prefixes, markers=engine.markers)
    finish(engine, work, scene, protocol, options, info)
    if final.exists():
        shutil.rmtree(final)
    work.rename(final)  # publish only complete results
    return final
