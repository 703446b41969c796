"""The on-disk result every engine's run ends in, read by ``dem_reference.reader``.

A result directory holds ``meta.json`` (status, parameters, timings, snapshot list),
``history.csv`` (one row per ``history_dtheta``: the ``HIST_KEYS``), one ``snap_NNN.npz`` per
snapshot (``SNAPSHOT_KEYS``; ``contacts`` has the ``CONTACT_FIELDS`` columns) and
``manifest.json`` (size and SHA-256 of every other file, written last: a result whose manifest
does not match its files is damaged and is rebuilt).

Body ids: 0 the xi-wall, 1 the eta-wall, ``2 + k`` the disk of lattice index ``k``.
Disk-disk rows: ``id1 < id2``, the normal from id1 to id2, ``fn, fs`` the force on id2.
Wall rows: ``id1`` the wall, ``id2`` the disk, the normal from the wall into the packing,
``fn, fs`` the force on the disk.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from linmodel import cache, infra

KIND = {"xi": 0, "eta": 1, "diag": 2, "xi-wall": 3, "eta-wall": 4, "other": 5}
WALL_BODY = {"xi": 0, "eta": 1}
DISK_BODY0 = 2
CONTACT_FIELDS = ["id1", "id2", "kind", "i", "j", "fn_x", "fn_y", "fs_x", "fs_y", "cp_x", "cp_y",
                  "n_x", "n_y", "overlap"]
HIST_KEYS = ["theta", "max_ratio", "n_sliding", "n_sliding_xi", "n_near", "n_row_at_limit", "n_row_ever_at_limit",
             "torque_row", "torque_wall", "unbalanced", "kinetic", "n_contacts", "iteration", "rate", "held"]
SNAPSHOT_KEYS = ["theta", "alpha", "iteration", "time", "contacts", "body_id", "i", "j", "pos", "refpos",
                 "rot", "vel", "wall_rot"]  # and, where the engine integrates displacements, tracked_pos
META = "meta.json"
HISTORY = "history.csv"
MANIFEST = "manifest.json"


class ResultError(RuntimeError):
    """A result directory that is incomplete or damaged: the message says what is wrong."""


def snapshot_name(index: int) -> str:
    return "snap_%03d.npz" % index


def write_json(path, obj):
    infra.write_json(path, obj, indent=1, fsync=True)


def write_snapshot(path, **arrays):
    missing = [k for k in SNAPSHOT_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"snapshot lacks {missing}")
    infra.atomic_write(path, lambda fh: np.savez(fh, **arrays), fsync=True)


def write_history(path, rows):
    arr = np.array([[r[k] for k in HIST_KEYS] for r in rows], dtype=float).reshape(-1, len(HIST_KEYS))
    infra.atomic_write(path, lambda fh: np.savetxt(fh, arr, delimiter=",", header=",".join(HIST_KEYS),
                                                   comments="", fmt="%.10g"), fsync=True)


def write_manifest(path):
    """Size and hash of every file of the result; written last, it marks the result complete
    (``linmodel.cache``: the one cache layer)."""
    cache.write_manifest(Path(path))


def read_json(path: Path, name: str) -> dict:
    """``path/name`` parsed, or ResultError saying it is missing or damaged."""
    try:
        obj = json.loads((Path(path) / name).read_text())
    except FileNotFoundError:
        raise ResultError(f"no {name} in {path}: the run did not finish") from None
    except (OSError, ValueError) as e:
        raise ResultError(f"{Path(path) / name} is unreadable ({e})") from None
    if not isinstance(obj, dict):
        raise ResultError(f"{Path(path) / name} is not a JSON object")
    return obj


def check_manifest(path, strict: bool = True):
    """ResultError unless the result is intact: its manifest lists its files (exactly, if
    ``strict``: a cache entry), each with its size and hash (``linmodel.cache.damage``)."""
    why = cache.damage(Path(path), strict=strict)
    if why is not None:
        raise ResultError(f"{path}: {why}")


def check_result(path, snapshot_thetas, theta_end) -> dict:
    """The meta of a complete, undamaged result for the requested snapshots, else ResultError."""
    path = Path(path)
    meta = read_json(path, META)
    if meta.get("status") != "done":
        raise ResultError(f"run in {path} has status {meta.get('status')!r}")
    have = {round(s["theta"], 9) for s in meta.get("snapshots", []) if (path / s["file"]).is_file()}
    missing = [t for t in snapshot_thetas if round(t, 9) not in have]
    if missing:
        raise ResultError(f"snapshots at theta {missing} never arrived in {path}")
    if not (path / HISTORY).is_file():
        raise ResultError(f"no {HISTORY} in {path}")
    h = np.atleast_1d(np.genfromtxt(path / HISTORY, delimiter=",", names=True))
    if h.size == 0 or h["theta"][-1] < theta_end - 1e-9:
        raise ResultError(f"history in {path} ends at theta {h['theta'][-1] if h.size else None}, "
                          f"expected {theta_end}")
    return meta
