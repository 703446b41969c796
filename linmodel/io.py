"""Atomic output: every file appears whole or not at all, so an interrupted run keeps every
finished snapshot and never leaves a half-written one."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


def _atomic(path: Path, write):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".part")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path, obj):
    _atomic(path, lambda fh: fh.write((json.dumps(obj, indent=2, sort_keys=True, default=_default) + "\n").encode()))


def write_text(path, text: str):
    _atomic(path, lambda fh: fh.write(text.encode()))


def write_csv(path, df):
    _atomic(path, lambda fh: fh.write(df.to_csv(index=False, float_format="%.17g").encode()))


def write_npz(path, **arrays):
    _atomic(path, lambda fh: np.savez_compressed(fh, **arrays))


def _default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o)}")


def save_figure(fig, path, **kw):
    """A matplotlib figure, written whole or not at all (the format from the file name)."""
    _atomic(path, lambda fh: fig.savefig(fh, format=Path(path).suffix.lstrip(".") or "png", **kw))
