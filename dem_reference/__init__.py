"""dem_reference: the V-container run in real DEM engines, read back in the model's vocabulary.

One engine interface (``engine``) with one folder per engine behind it (``yade``,
``liggghts``); what every engine shares lives once beside them: ``units`` and ``protocol``
(how a scene is driven), ``geometry`` (the container in DEM units), ``process`` (running the
engine), ``frames`` (raw output into the shared result), ``fileformat`` (that result on disk)
and ``reader`` (it as pandas tables).

    import dem_reference, linmodel
    path = dem_reference.run("yade", linmodel.Scene(L=10), dem_reference.Protocol(theta_end=3))
    run = dem_reference.load(path)            # run.contacts(theta), run.bodies(theta), run.history()
"""
from __future__ import annotations

import importlib

from .engine import DEFAULT_CACHE, Engine, cached_result, finish, result_dir
from .engine import run as _run
from .options import RequestError
from .process import DEMError, RunLimits, RunStopped
from .protocol import Protocol, ProtocolError, default_protocol
from .reader import DemRun, load
from .units import DEFAULT_UNITS, Units

# name -> engine: what the comparison driver, the CLIs, the Makefile's ENGINE= and the tests
# iterate over. Each is the ENGINE of its folder; a new engine is one more name in this line (see
# README, "Adding an engine").
ENGINES: dict[str, Engine] = {e.name: e for e in (importlib.import_module(f".{m}", __name__).ENGINE for m in ("yade", "liggghts"))}
# what a command runs when no engine is named: the first registered one
DEFAULT_ENGINE = next(iter(ENGINES))


def get_engine(name) -> Engine:
    """The registered engine called ``name`` (or ``name`` itself if it is an Engine)."""
    if isinstance(name, Engine):
        return name
    try:
        return ENGINES[name]
    except KeyError:
        raise RequestError(f"engine must be one of {sorted(ENGINES)}, got {name!r}") from None


def run(engine, scene, protocol: Protocol | None = None, options=None, cache_dir=None, *, progress: bool = True,
        force: bool = False, limits: RunLimits | None = None):
    """Run (or reuse from the cache, or resume from a checkpoint) ``engine`` (a name in ``ENGINES``)
    on ``scene``; the result directory. ``limits``: the stall and time limits and the checkpoint
    interval (never part of the cache key)."""
    return _run(get_engine(engine), scene, protocol, options, cache_dir, progress=progress, force=force,
                limits=limits)


__all__ = ["ENGINES", "DEFAULT_ENGINE", "get_engine", "run", "load", "DemRun", "Protocol", "ProtocolError", "default_protocol",
           "DEMError", "RunStopped", "RunLimits", "RequestError", "Engine", "Units", "DEFAULT_UNITS", "DEFAULT_CACHE", "cached_result",
           "result_dir", "finish"]
