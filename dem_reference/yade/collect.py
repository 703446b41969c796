"""YADE's raw output (one ``frames/frame_NNNNN.npz`` per history angle and ``engine.json``) read
back into the shared result: the post-processing code, whose text is part of the cache key."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..frames import FrameError, Frames, RawFrame
from ..geometry import Geometry

FRAME_KEYS = ("pos", "vel", "omega", "rot", "pairs", "f_pair", "wall", "wall_disk", "f_wall", "wall_overlap")
FRAMES_DIR = "frames"
ENGINE_META = "engine.json"


def collect(work: Path, scene, protocol) -> dict:
    """The frames of a finished script in ``work`` into the shared result; the meta to write."""
    engine_meta = json.loads((work / ENGINE_META).read_text())
    frames = Frames(Geometry(scene, protocol), work)
    files = sorted((work / FRAMES_DIR).glob("frame_*.npz"))
    if len(files) != engine_meta["frames"]:
        raise FrameError(f"{len(files)} frames in {work / FRAMES_DIR}, the script wrote {engine_meta['frames']}")
    for f in files:
        d = np.load(f)
        frames.add(RawFrame(theta=float(d["theta"]), alpha=float(d["alpha"]), iteration=int(d["iteration"]),
                            time=float(d["time"]), rate=float(d["rate"]),
                            held=int(d["held"]) if "held" in d.files else 0, **{k: d[k] for k in FRAME_KEYS}))
    return dict(engine_meta, **frames.finish())
