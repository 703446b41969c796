"""YADE (Debian's ``yade``) behind the engine interface: a standalone scene script, run headless
with a launcher of our own that opens no network port, its raw frames read back."""
from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

from linmodel import infra
from linmodel.outdir import file_digest

from ..engine import Engine
from ..geometry import Geometry
from ..protocol import RATE_FULL_UP_TO_L, settle_tol_for
from . import collect as collect_module
from . import settled
from .script import CHECKPOINT_FORMAT, SCRIPT, YadeOptions, check, script_text, time_steps

LAUNCHER = Path(__file__).with_name("launcher.py")
SMALL_SCENE_SLIDING_FACTOR = 0.25  # of the default rate where contacts slide, up to RATE_FULL_UP_TO_L
DEBIAN_PYTHON = os.environ.get("DEM_YADE_PYTHON", "/usr/bin/python3")
STOCK_YADE = os.environ.get("DEM_YADE", "/usr/bin/yade")
CHECKPOINT_DIR = "checkpoint"  # the script's: sim-NNNNNN.yade, state-NNNNNN.json, request


def _last_number(name: str) -> int | None:
    m = re.search(r"(\d+)\.\w+$", name)
    return int(m.group(1)) if m else None


class YadeEngine(Engine):
    name = "yade"
    title = "YADE"
    packages = ("yade",)
    driving = "lands on every history row in whole steps at one rate a little below the set one"
    write_command = "write-script"
    Options = YadeOptions
    progress_prefixes = ("PROGRESS", "SETTLED", "RELAX", "DAMPING", "CHECKPOINT", "RESUMED", "STOPPED", "DONE")
    markers = {"settled": "SETTLED", "stopped": "STOPPED"}

    def available(self) -> bool:
        return Path(STOCK_YADE).exists() and Path(DEBIAN_PYTHON).exists()

    def comparison_protocol(self, base, rate_factor=None, scene=None):
        # Where contacts slide YADE must turn slower than the default to follow the model's
        # fingers (up to RATE_FULL_UP_TO_L; above it the default rate is already slowed with L).
        # Until the first contact nears its limit the state is elastic and the default is free.
        # The rate ladders behind this: docs/dem_protocol.md.
        # What the settling leaves of the soft modes grows with L: above L = 30 YADE settles to
        # settle_tol_for(L) (LIGGGHTS, whose check is its own, to liggghts_settle_tol).
        if scene is not None:
            base = base.replace(settle_tol=settle_tol_for(scene.L, base.settle_tol))
        if rate_factor is None:
            rate_factor = SMALL_SCENE_SLIDING_FACTOR if scene is None or scene.L <= RATE_FULL_UP_TO_L else 1.0
        if rate_factor == 1.0:
            return base.replace(rate_elastic=None)
        return base.replace(rate=rate_factor * base.rate, rate_elastic=base.rate)

    def uncertainty_variants(self, protocol, options):
        # and the other local damping of the elastic phase (docs/dem_protocol.md: the damping
        # moves the pre-onset lag, so its effect belongs in YADE's uncertainty)
        other = 0.3 if options.damping_elastic < 0.2 else 0.1
        return super().uncertainty_variants(protocol, options) + [
            (f"elastic-phase damping {other:g}", protocol, options.replace(damping_elastic=other))]

    def check(self, scene, protocol, options):
        check(scene, protocol)

    def inputs(self, scene, protocol, options):
        return {SCRIPT: script_text(scene, protocol, options)}

    # the comparison's runs of a scene share one settling (dem_reference.yade.settled); False:
    # each run settles itself (the same bits, as tests/test_dem_yade.py checks)
    share_settling = True

    def shared_start(self, scene, protocol, options, cache_dir, limits, progress):
        if not self.share_settling or options.vtk_every:  # VTK of frame 0 needs the state a step computes
            return []
        return [f"settled={settled.ensure_settled(self, scene, protocol, options, cache_dir, limits, progress)}"]

    def command(self, work, options, resume=None):
        return [DEBIAN_PYTHON, str(LAUNCHER), str(work / SCRIPT), f"out={work}"] + (["resume=1"] if resume else [])

    def post_processing(self):
        return (collect_module,)

    def time_steps(self, scene, protocol, options):
        g = Geometry(scene, protocol)
        rate = min(r for r in (protocol.rate, protocol.rate_elastic, protocol.rate_fast) if r is not None)
        return protocol.theta_end * g.rad_per_theta / (rate * time_steps(g, options)[1])

    def collect(self, work, scene, protocol, options, info):
        return collect_module.collect(work, scene, protocol)

    def discard_raw(self, work):
        shutil.rmtree(work / collect_module.FRAMES_DIR, ignore_errors=True)
        (work / collect_module.ENGINE_META).unlink(missing_ok=True)
        shutil.rmtree(work / CHECKPOINT_DIR, ignore_errors=True)

    # --- checkpoints (written by the script itself: scene_template.py, "checkpoints") --------
    def checkpoint(self, work):
        states = sorted((Path(work) / CHECKPOINT_DIR).glob("state-[0-9]*.json"))
        if not states:
            return None
        try:
            s = json.loads(states[-1].read_text())  # the script loads the last committed one
            sim = states[-1].parent / s["sim"]
            if (s.get("format") != CHECKPOINT_FORMAT or not sim.is_file() or sim.stat().st_size != s["size"]
                    or file_digest(sim) != s["sha256"]):
                return None
            return dict(theta=float(s["theta"]), state=states[-1].name, sim=s["sim"], n_frames=int(s["n_frames"]))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def request_checkpoint(self, work, stop=False):
        infra.write_text(Path(work) / CHECKPOINT_DIR / "request", "stop" if stop else "checkpoint")

    def prepare_resume(self, work, checkpoint):
        work = Path(work)
        for f in (work / collect_module.FRAMES_DIR).iterdir():
            n = _last_number(f.name)
            if f.name.endswith(".part") or n is None or n >= checkpoint["n_frames"]:
                f.unlink()
        for f in (work / "vtk").glob("*.vtk") if (work / "vtk").is_dir() else ():
            n = _last_number(f.name)
            if n is not None and n >= checkpoint["n_frames"]:
                f.unlink()
        (work / collect_module.ENGINE_META).unlink(missing_ok=True)
        for f in (work / CHECKPOINT_DIR).iterdir():
            if f.name not in (checkpoint["state"], checkpoint["sim"]):
                f.unlink()


ENGINE = YadeEngine()


__all__ = ["ENGINE", "YadeEngine", "YadeOptions", "script_text", "STOCK_YADE", "CHECKPOINT_DIR"]
