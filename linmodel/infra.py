"""What every package of the project needs and none of them is about: files written whole or
not at all, JSON, checks of plain parameter values, and one thread per process.

Used by ``linmodel``, ``dem_reference`` and ``comparisons`` alike, so each rule lives once.
"""
from __future__ import annotations

import contextlib
import json
import math
import numbers
import os
import tempfile
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from .figcheck import FigureLayoutError, layout_problems


class InputError(ValueError):
    """A parameter outside its allowed range; the message names it and the range."""


# --- files that appear whole or not at all ------------------------------------------------------
# a file being written: a name no user would choose, so that what a killed run leaves is known to
# be the project's (linmodel.outdir removes these and nothing else)
TEMP_PREFIX = ".kitsunezaki-part-"


def atomic_write(path, write, fsync: bool = False):
    """Write ``path`` through ``write(fh)`` into a temporary file beside it, then rename it into
    place: an interrupted run never leaves half a file. ``fsync`` also waits for the disk (for
    results that must survive a crash of the machine, not only of the process)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=TEMP_PREFIX + path.name + "-")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_bytes(path, data: bytes, fsync: bool = False):
    atomic_write(path, lambda fh: fh.write(data), fsync)


def write_text(path, text: str, fsync: bool = False):
    write_bytes(path, text.encode(), fsync)


def json_text(obj, indent: int = 2) -> str:
    """Sorted keys, numpy scalars and arrays as plain numbers and lists."""
    return json.dumps(obj, indent=indent, sort_keys=True, default=_json_default) + "\n"


def write_json(path, obj, indent: int = 2, fsync: bool = False):
    write_text(path, json_text(obj, indent), fsync)


def write_csv(path, df, inputs=()):
    """A DataFrame with every computed float to 17 significant digits (read back bit for bit).
    The columns named in ``inputs`` hold values a user typed: they are written as the shortest
    text that reads back as the same float (``repr``), so that 0.3 stays 0.3."""
    df = df.copy() if inputs else df
    for c in inputs:
        if c in df:
            df[c] = [_shortest(v) for v in df[c]]
    write_bytes(path, df.to_csv(index=False, float_format="%.17g").encode())


def _shortest(v):
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else repr(float(v))
    return v


def write_npz(path, **arrays):
    atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))


def save_figure(fig, path, **kw):
    """A matplotlib figure (the format from the file name), checked first at the resolution it is
    written at (``linmodel.figcheck``): a text off the canvas or on top of another raises
    ``FigureLayoutError`` naming the file and each defect, and nothing is written."""
    problems = layout_problems(fig, dpi=kw.get("dpi"))
    if problems:
        raise FigureLayoutError(f"figure {path} has layout defects: " + "; ".join(problems))
    atomic_write(path, lambda fh: fig.savefig(fh, format=Path(path).suffix.lstrip(".") or "png", **kw))


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o)}")


# --- plain parameter values -------------------------------------------------------------------
def is_real(value) -> bool:
    """A finite real number: numpy scalars count, bools and strings do not."""
    return (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
            and math.isfinite(float(value)))


def finite(name: str, value, error=InputError) -> float:
    """``value`` as a finite float, or ``error`` naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {value!r}")
    return v


def integer(name: str, value, low: int, error=InputError) -> int:
    """``value`` as an int >= ``low``: integers and integral floats (numpy ones included)."""
    ok = isinstance(value, numbers.Integral) or (is_real(value) and float(value).is_integer())
    if isinstance(value, (bool, np.bool_)) or not ok or int(value) < low:
        raise error(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


# --- threads -----------------------------------------------------------------------------------
# On a machine shared by the model and the engines, threaded BLAS beside other work costs more
# than it gains: every process of the project runs one thread unless the user asks for more.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def thread_env(n: int = 1, base: dict | None = None) -> dict:
    """``base`` (default: this process's environment) with every thread count set to ``n``, for a
    child process (an engine, a Dask worker)."""
    env = dict(os.environ if base is None else base)
    env.update({k: str(int(n)) for k in THREAD_VARIABLES})
    return env


@contextlib.contextmanager
def limit_threads(n: int = 1):
    """BLAS and OpenMP pools of this process held at ``n`` threads inside the block."""
    with threadpool_limits(limits=int(n)):
        yield
