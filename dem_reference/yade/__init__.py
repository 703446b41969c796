"""YADE (Debian's ``yade``) behind the engine interface: a standalone scene script, run headless
with a launcher of our own that opens no network port, its raw frames read back."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..engine import Engine
from ..frames import FrameError, Frames, RawFrame
from ..geometry import Geometry
from ..protocol import RATE_FULL_UP_TO_L
from .script import SCRIPT, YadeOptions, check, script_text

LAUNCHER = Path(__file__).with_name("launcher.py")
SMALL_SCENE_SLIDING_FACTOR = 0.25  # of the default rate where contacts slide, up to RATE_FULL_UP_TO_L
DEBIAN_PYTHON = os.environ.get("DEM_YADE_PYTHON", "/usr/bin/python3")
STOCK_YADE = os.environ.get("DEM_YADE", "/usr/bin/yade")
FRAME_KEYS = ("pos", "vel", "omega", "rot", "pairs", "f_pair", "wall", "wall_disk", "f_wall", "wall_overlap")


class YadeEngine(Engine):
    name = "yade"
    title = "YADE"
    packages = ("yade",)
    write_command = "write-script"
    Options = YadeOptions
    progress_prefixes = ("PROGRESS", "SETTLED", "RELAX", "DAMPING", "DONE")
    markers = {"settled": "SETTLED"}

    def available(self) -> bool:
        return Path(STOCK_YADE).exists() and Path(DEBIAN_PYTHON).exists()

    def comparison_protocol(self, base, rate_factor=None, scene=None):
        # Where contacts slide YADE must turn slower than the default to follow the model's
        # fingers (up to RATE_FULL_UP_TO_L; above it the default rate is already slowed with L).
        # Until the first contact nears its limit the state is elastic and the default is free.
        # The rate ladders behind this: docs/dem_protocol.md.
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

    def command(self, work, options):
        return [DEBIAN_PYTHON, str(LAUNCHER), str(work / SCRIPT), f"out={work}"]

    def collect(self, work, scene, protocol, options, info):
        engine_meta = json.loads((work / "engine.json").read_text())
        frames = Frames(Geometry(scene, protocol), work)
        files = sorted((work / "frames").glob("frame_*.npz"))
        if len(files) != engine_meta["frames"]:
            raise FrameError(f"{len(files)} frames in {work / 'frames'}, the script wrote {engine_meta['frames']}")
        for f in files:
            d = np.load(f)
            frames.add(RawFrame(theta=float(d["theta"]), alpha=float(d["alpha"]), iteration=int(d["iteration"]),
                                time=float(d["time"]), rate=float(d["rate"]),
                                held=int(d["held"]) if "held" in d.files else 0, **{k: d[k] for k in FRAME_KEYS}))
        meta = dict(engine_meta, **frames.finish())
        shutil.rmtree(work / "frames")
        (work / "engine.json").unlink()
        return meta


ENGINE = YadeEngine()


__all__ = ["ENGINE", "YadeEngine", "YadeOptions", "script_text", "STOCK_YADE"]
