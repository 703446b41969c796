"""The engine interface, and the one ``run`` every engine goes through.

An engine (``dem_reference.yade``, ``dem_reference.liggghts``) declares its name, whether it is
installed, its own options, how a scene and a protocol become input files, the command that
runs them, how its raw output becomes the shared result (``fileformat``, via ``frames``), and
how it checkpoints and resumes. ``run`` does the rest once for all: the cache, the work
directory (taken over from a dead run that left a checkpoint), the limits (``RunLimits``: a
stall, a total time, the checkpoint interval), the failure checks, progress, and publishing
only complete results.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

from linmodel import infra
from linmodel.provenance import environment
from linmodel.scene import Scene

from . import fileformat, frames, geometry, workdir
from . import fileformat as ff
from .frames import FrameError
from .options import EngineOptions, RequestError, make_options
from .process import DEMError, Interrupted, RunLimits, RunStopped, execute
from .protocol import Protocol

DEFAULT_CACHE = Path(os.environ.get("DEM_CACHE", Path.home() / ".cache" / "kitsunezaki-dem"))
# A request whose estimated time steps exceed this is refused before any engine starts: far above
# what the paper's scenes take (docs/dem_protocol.md, "The cost bound"), far below a mistyped theta_end
MAX_TIME_STEPS = 1e9
# The round-off variant's jitter of the start (Protocol.start_jitter, in m g / k_n): measured
# first on the default scene, where YADE's slipped set at theta = 14 moved by 0.04 in Jaccard
# distance with the way its wall met the history rows alone, more than its other variants spread it
START_JITTER = 1e-3


class Engine:
    """What one DEM engine has to say; subclasses fill in the class attributes and methods."""

    name = ""            # registry key and cache prefix, e.g. "yade"
    title = ""           # in reports, e.g. "YADE"
    packages = ()        # Debian packages that provide it
    # How the wall is driven onto the history rows, in a report's words: a report records it, so
    # that one made before a change of the driving says so (the driving is in the generated
    # inputs, so a cached run always has the driving of the code that finds it)
    driving = ""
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

    def command(self, work: Path, options, resume: dict | None = None) -> list:
        """The command that runs the inputs in ``work``; ``resume``: from this checkpoint on."""
        raise NotImplementedError

    def post_processing(self) -> tuple:
        """The modules (besides ``frames``, ``fileformat`` and ``geometry``) whose code turns this
        engine's raw output into the result: their text is part of the cache key."""
        return (inspect.getmodule(type(self)),)

    def time_steps(self, scene: Scene, protocol: Protocol, options) -> float | None:
        """About how many time steps the run takes (None: no estimate)."""
        return None

    def checkpoint(self, work: Path) -> dict | None:
        """The last complete checkpoint in ``work`` (a dict with at least ``theta``), else None."""
        return None

    def request_checkpoint(self, work: Path, stop: bool = False) -> None:
        """Ask the engine running in ``work`` for a checkpoint at its next safe point (then to stop)."""

    def prepare_resume(self, work: Path, checkpoint: dict) -> None:
        """Make ``work`` what it was when ``checkpoint`` was written (later output goes)."""

    def shared_start(self, scene: Scene, protocol: Protocol, options, cache_dir: Path, limits: RunLimits,
                     progress: bool) -> list:
        """Arguments for ``command`` that start a fresh run from a state it shares with other runs
        (made first if it is missing, e.g. YADE's settled state); none by default."""
        return []

    def discard_raw(self, work: Path) -> None:
        """Remove the raw output and the checkpoints from a run's folder once its result is
        written and checked (until then a failure can still resume)."""
        shutil.rmtree(Path(work) / "checkpoint", ignore_errors=True)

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
        Every engine: half the wall rate (a quasi-static result must not depend on it), and the
        disks started off their sites by ``START_JITTER`` (round-off's ensemble: the late state,
        where the zones compete, goes another way with it; the other variants change the driving
        and may keep the late state's path)."""
        half = protocol.replace(rate=0.5 * protocol.rate,
                                rate_elastic=None if protocol.rate_elastic is None else 0.5 * protocol.rate_elastic)
        return [("half the rate", half, options),
                (f"disks started off their sites by {START_JITTER:g} m g / k_n", protocol.replace(start_jitter=START_JITTER),
                 options)]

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


def post_processing_files(engine: Engine) -> list:
    """The source files whose code turns the engine's raw output into the result. Any change of
    their text is a new key for every run of the engine, so every cached run is made again (hours
    at L = 100): what only writes inputs lives elsewhere (``start``, each engine's writers), and
    the inputs' text is in the key on its own."""
    mods = (frames, fileformat, geometry, *engine.post_processing())
    return sorted({Path(inspect.getfile(m)).resolve() for m in mods})


def code_digest(engine: Engine) -> str:
    """Hash of the post-processing code (``post_processing_files``): a change there must not reuse
    results made by the old code; a change elsewhere (the CLI, comments of the engine's driver)
    does not touch results."""
    h = hashlib.sha256()
    for path in post_processing_files(engine):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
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


def check_request(engine: Engine, scene: Scene, protocol: Protocol, options) -> None:
    """RequestError for what the engine cannot run, or a run too long to be meant (before anything
    is written)."""
    engine.check(scene, protocol, options)
    n = engine.time_steps(scene, protocol, options)
    if n is not None and not n <= MAX_TIME_STEPS:
        raise RequestError(f"theta_end = {protocol.theta_end:g} (--theta-end) would take about {n:.2g} time steps of "
                           f"{engine.title} at the rate {protocol.rate:.3g} rad per time unit (--rate), more than "
                           f"{MAX_TIME_STEPS:.0e}: lower --theta-end or raise --rate")


def finish(engine: Engine, work: Path, scene: Scene, protocol: Protocol, options, info: dict) -> dict:
    """Turn an engine's raw output in ``work`` into the shared result, checked and with its
    manifest (also for output of a run made by hand, e.g. with the stock YADE launcher)."""
    try:
        meta = engine.collect(Path(work), scene, protocol, options, info)
        meta.setdefault("run_id", uuid.uuid4().hex)
        seconds, untimed = workdir.timed_seconds(work)
        if untimed:  # a segment killed outright: the sum is what is known, a lower bound
            meta["wall_seconds_untimed_segments"] = untimed
        meta.update(status="done", engine=engine.name, wall_seconds=info.get("seconds") if seconds is None else seconds,
                    options=options.to_dict(), engine_version=engine.version(), environment=environment(),
                    resumed_from_theta=workdir.resumed_from(work))
        ff.write_json(Path(work) / ff.META, meta)
        ff.check_result(work, protocol.snapshot_thetas(), protocol.theta_end)
        engine.discard_raw(Path(work))
        ff.write_manifest(work)
    except (FrameError, ff.ResultError, OSError, KeyError, ValueError) as e:
        raise DEMError(f"{engine.title} output in {work} is not a complete run: {e}") from None
    return meta


# seconds between looks at another process's run of the same request
TWIN_POLL_SECONDS = 5.0


def _wait_for_twin(engine: Engine, final: Path, protocol: Protocol, progress: bool) -> bool:
    """While another live process (or another thread of this one) runs this very request, wait
    for it instead of running it a second time beside it: True when its complete result is there,
    False when no live run is left (the caller then takes over a dead one's checkpoint or starts).
    ``stop_running`` while waiting raises RunStopped (nothing of this process's is running)."""
    from .process import stops

    stops0, said = stops()[0], False
    while True:  # the caller has just found no complete result: look for a live run first
        live = [w for w in sorted(final.parent.glob(final.name + ".running-*")) if workdir.owner_alive(w)]
        if not live:
            return False
        if not said:
            _say(progress, engine, f"waiting: another run of the same request is under way in {live[0]} "
                                   f"(pid {workdir.owner_pid(live[0])}); its result is taken when it is done")
            said = True
        count, reason = stops()
        if count != stops0:
            raise RunStopped(f"{engine.title} run stopped while waiting for another run of the same request "
                             f"({live[0]}): {reason}. Nothing of this run was started; that run goes on",
                             work=None, theta=None, reason=reason)
        time.sleep(TWIN_POLL_SECONDS)
        if final.exists():
            try:
                check_complete(final, protocol)
                _say(progress, engine, f"the other run finished: {final}")
                return True
            except ff.ResultError:
                pass


def _say(progress, engine, msg):
    if progress:
        print(f"[{engine.name}] {msg}", file=sys.stderr, flush=True)


def _kept(engine: Engine, reason: str, work: Path, checkpoint: dict | None, limits: RunLimits) -> str:
    if checkpoint is None:
        return (f"{engine.title} run stopped: {reason}. It wrote no checkpoint yet (the first comes "
                f"{limits.checkpoint_minutes:g} min (--checkpoint-minutes) into the turning wall), so a rerun "
                f"starts afresh ({work})")
    return (f"{engine.title} run stopped: {reason}. Its work is kept in {work}, checkpointed at theta = "
            f"{checkpoint['theta']:.6g}: rerun the same command to resume from there (--force starts afresh)")


def run(engine: Engine, scene: Scene, protocol: Protocol | None = None, options=None, cache_dir=None, *,
        progress: bool = True, force: bool = False, limits: RunLimits | None = None) -> Path:
    """Run (or reuse) ``engine`` on ``scene`` under ``protocol``; the result directory. A dead
    run of the same request that left a checkpoint is resumed (``force``: start afresh)."""
    protocol = protocol or Protocol()
    options = options if options is not None else engine.Options()
    limits = limits or RunLimits()
    if not engine.available():
        raise DEMError(engine.missing())
    check_request(engine, scene, protocol, options)
    files = engine.inputs(scene, protocol, options)
    final = result_dir(engine, scene, protocol, options, cache_dir, files)
    if final.exists() and not force:
        try:
            check_complete(final, protocol)
            _say(progress, engine, f"cached: {final}")
            return final
        except ff.ResultError as e:
            _say(True, engine, f"cached result damaged, rebuilding: {e}")
    if not force and _wait_for_twin(engine, final, protocol, progress):
        return final
    with workdir.claim(engine, final, fresh=force) as (work, checkpoint):
        if checkpoint is None:
            engine.write_inputs(scene, protocol, options, work)
            infra.write_text(work / "request.json", json.dumps(
                {"engine": engine.name, "scene": scene.to_dict(), "protocol": protocol.to_dict(),
                 "options": options.to_dict(), "key": final.name.rsplit("-", 1)[-1]}, indent=1, sort_keys=True))
        else:
            engine.prepare_resume(work, checkpoint)
            _say(progress, engine, f"resuming {work.name} from its checkpoint at theta = {checkpoint['theta']:.6g}")
        workdir.add_segment(work, checkpoint)
        try:
            # before this run's own clock: a shared state made here is a run of its own, with its own time
            shared = [] if checkpoint is not None else engine.shared_start(scene, protocol, options, final.parent,
                                                                          limits, progress)
            t_segment = time.monotonic()
            try:
                info = execute(engine.command(work, options, checkpoint) + shared, work, label=engine.name, limits=limits,
                               env=engine.env(options), progress=progress, progress_prefixes=engine.progress_prefixes,
                               error_prefixes=engine.error_prefixes, markers=engine.markers,
                               request_checkpoint=lambda stop: engine.request_checkpoint(work, stop))
            finally:  # a resumed run's time is that of all its segments
                workdir.end_segment(work, time.monotonic() - t_segment)
        except Interrupted as e:
            ck = engine.checkpoint(work)
            raise RunStopped(_kept(engine, e.reason, work, ck, limits) + ".\n--- last output ---\n" + e.tail,
                             work=work, theta=None if ck is None else ck["theta"], reason=e.reason) from None
        except DEMError as e:  # a crash: what it checkpointed is not lost either
            ck = engine.checkpoint(work)
            if ck is None:
                raise
            first, _, rest = str(e).partition("\n")
            raise DEMError(f"{first} Its work is kept, checkpointed at theta = {ck['theta']:.6g}: the same command "
                           f"resumes from there (--force starts afresh).\n{rest}") from None
        (work / workdir.OWNER).unlink(missing_ok=True)
        finish(engine, work, scene, protocol, options, info)
        if final.exists():
            shutil.rmtree(final)
        work.rename(final)  # publish only complete results
    return final
