"""YADE's settled state, shared by the runs of a scene that differ only in how the wall turns.

The frictionless settling (``scene_template.py``: "1. settle", "Shared settling") reads nothing of
the wall's rate, the dampings after it, the history or the friction (switched on after it): the
comparison's YADE runs and their variants (half the rate, the other elastic-phase damping), and
the scenes of a sweep over mu, settle to the same state, bit for bit, and at L = 100 (settle_tol
3e-6) that settling is a large part of each run. It is made once, by the settling alone of the
*settle request* (the run's request with mu and every turning field at its default), kept in the
cache beside the results under that request's key, and loaded by every run that shares it.
Under a file lock, so that runs started together wait for the one that settles instead of
settling beside it.
"""
from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import shutil
import sys
import time
from pathlib import Path

from linmodel import Scene
from linmodel.outdir import file_digest

from ..process import DEMError, Interrupted, execute, stops
from ..protocol import Protocol
from .script import YadeOptions

# the fields that act only once the wall turns (scene_template.py reads them after settle())
TURNING_PROTOCOL = ("rate", "rate_elastic", "rate_fast", "elastic_ratio", "near_limit", "event_unbalanced",
                    "control_t0", "relax_unbalanced", "relax_max_t0", "theta_end", "snapshots", "history_dtheta",
                    "history_fine", "max_unbalanced")
TURNING_OPTIONS = ("damping", "damping_elastic", "vtk_every")
STATE = "settled.json"
SIM, FRAME0 = "settled.yade", "frame_00000.npz"  # beside it (scene_template.py: finish_settled)


def settle_scene(scene: Scene) -> Scene:
    """The scene whose settling ``scene`` shares: its friction at the default (the settling is
    frictionless; ``friction_on`` sets mu after it)."""
    return dataclasses.replace(scene, mu=Scene.mu)


def settle_request(protocol: Protocol, options: YadeOptions) -> tuple[Protocol, YadeOptions]:
    """The request whose settling every run of ``(protocol, options)`` shares: the turning fields
    at their defaults, everything else (the settling's tolerance, damping and time step, the
    start, the units, the walls) as given."""
    p0, o0 = Protocol(), YadeOptions()
    # rate None: the default in the protocol's own units
    p = protocol.replace(**{k: getattr(p0, k) for k in TURNING_PROTOCOL if k != "rate"}, rate=None)
    return p, options.replace(**{k: getattr(o0, k) for k in TURNING_OPTIONS})


def settled_dir(engine, scene, protocol, options, cache_dir: Path) -> Path:
    """Where the settled state shared by ``(scene, protocol, options)`` is kept."""
    from ..engine import run_key

    p, o = settle_request(protocol, options)
    s = settle_scene(scene)
    return Path(cache_dir) / f"{engine.name}-L{scene.L}-settled-{run_key(engine, s, p, o, engine.inputs(s, p, o))}"


def settled_seconds(sdir: Path) -> float | None:
    """The wall seconds the shared settling took; None: not made yet, or damaged (the saved
    state not the one its settled.json hashed, or frame 0 missing), to be made again."""
    try:
        st = json.loads((Path(sdir) / STATE).read_text())
        sim = Path(sdir) / SIM
        if sim.stat().st_size != st["size"] or file_digest(sim) != st["sha256"] or not (Path(sdir) / FRAME0).is_file():
            return None
        return float(st["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _wait_for(lock, poll: float = 0.5):
    """The lock, waited for as a run waits for its engine: a stop (``stop_running``: Ctrl-C, a
    failing engine beside it) ends the wait with ``Interrupted``, as it would end the run."""
    n0 = stops()[0]
    while True:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            count, reason = stops()
            if count != n0:
                raise Interrupted(reason or "asked to stop", "", True) from None
            time.sleep(poll)


def ensure_settled(engine, scene, protocol, options, cache_dir: Path, limits, progress: bool) -> Path:
    """The settled state's folder, made first by the settle request's settling alone if it is
    missing (other runs that need it wait on the lock meanwhile; a stop or a limit while it
    settles stops the run that asked for it, with nothing kept, as a run's own settling would)."""
    sdir = settled_dir(engine, scene, protocol, options, cache_dir)
    if settled_seconds(sdir) is not None:
        return sdir
    sdir.parent.mkdir(parents=True, exist_ok=True)
    lock_path = Path(f"{sdir}.lock")
    with open(lock_path, "w") as lock:
        if progress:
            print(f"[{engine.name}] settled state: {sdir.name} (waiting for the run that settles it, if any)",
                  file=sys.stderr, flush=True)
        _wait_for(lock)
        if settled_seconds(sdir) is not None:
            return sdir
        shutil.rmtree(sdir, ignore_errors=True)  # a damaged one: made again
        for stale in sdir.parent.glob(f"{sdir.name}.settling-*"):  # of a settling killed outright
            if not Path(f"/proc/{stale.name.rsplit('-', 1)[-1]}").exists():
                shutil.rmtree(stale, ignore_errors=True)
        p, o = settle_request(protocol, options)
        work = Path(f"{sdir}.settling-{os.getpid()}")
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir()
        try:
            engine.write_inputs(settle_scene(scene), p, o, work)
            execute(engine.command(work, o) + [f"settled={sdir}", "settle_only=1"], work,
                    label=f"{engine.name} settling", limits=limits, env=engine.env(o), progress=progress,
                    progress_prefixes=engine.progress_prefixes, error_prefixes=engine.error_prefixes)
        finally:
            shutil.rmtree(work, ignore_errors=True)
            # the lock only spares work: a run that opened it before this unlink still finds the
            # state (or settles again, to the same bits, and the first rename wins)
            lock_path.unlink(missing_ok=True)
        if settled_seconds(sdir) is None:
            raise DEMError(f"{engine.title}'s settling ended without the settled state in {sdir}")
    return sdir
