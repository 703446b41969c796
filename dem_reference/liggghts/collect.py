"""LIGGGHTS' raw output (the deck's dumps under ``dump/``, one set per history interval) read back
into the shared result: the post-processing code, whose text is part of the cache key."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from linmodel import infra

from ..frames import FrameError, Frames, RawFrame
from ..geometry import Geometry
from .deck import DUMP_DIR
from .layout import DeckGeometry

LOG = "log.lammps"


def read_dump(path: Path, ncol: int) -> np.ndarray:
    """The rows of one LIGGGHTS dump file (after its 9 header lines), as many as its header says:
    a dump cut short (a full disk: LIGGGHTS does not check its writes) is an error, not fewer
    contacts."""
    with open(path) as f:
        lines = f.readlines()
    if len(lines) < 9 or not lines[2].startswith("ITEM: NUMBER OF"):
        raise FrameError(f"{path}: not a complete LIGGGHTS dump (no header)")
    count = int(lines[3])
    rows = [ln for ln in lines[9:] if ln.strip()]
    if len(rows) != count or (rows and not rows[-1].endswith("\n")):
        raise FrameError(f"{path}: {len(rows)} rows, its header says {count} (cut short?)")
    if not rows:
        return np.zeros((0, ncol))
    arr = np.loadtxt(rows, ndmin=2)
    if arr.shape[1] != ncol:
        raise FrameError(f"{path}: {arr.shape[1]} columns, expected {ncol}")
    return arr


def dump_steps(work: Path) -> list:
    return sorted(int(m.group(1)) for p in (work / DUMP_DIR).glob("atoms.*.txt")
                  if (m := re.match(r"atoms\.(\d+)\.txt$", p.name)))


def fitted_wall_angle(dg: DeckGeometry, atoms: np.ndarray, walls: np.ndarray) -> float:
    """The turning wall's opening in rad, fitted to the engine's own disk-wall overlaps (an
    independent check that the mesh turned by the requested angle)."""
    g, fr = dg.g, dg.frame
    mesh = 0 if g.scene.rotating == "xi" else 1
    sel = walls[:, 0].astype(int) == mesh
    p = atoms[walls[sel, 1].astype(int) - 1, 2:4]  # engine frame: pivot at the origin
    n0 = g.wall_dirs(g.scene.rotating)[1] @ fr.R.T
    dn = g.spin * np.array([-n0[1], n0[0]])
    c = p @ dn
    b = g.a - walls[sel, 4] - p @ n0
    return float((c @ b) / (c @ c)) if (c @ c) > 0 else float("nan")


def collect(work: Path, scene, protocol, options, info: dict) -> dict:
    """The dumps of a finished deck in ``work`` into the shared result; the meta to write."""
    if "settled_seconds" not in info:
        raise FrameError(f"LIGGGHTS ended without settling ({work})")
    g = Geometry(scene, protocol)
    dg = DeckGeometry(g, options)
    fr = dg.frame
    n_h, omega, n_int, _ = dg.turning_plan()
    dt = dg.dt()
    steps = dump_steps(work)
    planned = dg.frame_steps()
    expected = list(planned)
    if steps != expected:
        missing = sorted(set(expected) - set(steps))
        raise FrameError(f"LIGGGHTS dumps incomplete in {work / DUMP_DIR}: missing steps {missing[:5]}"
                         f"{'...' if len(missing) > 5 else ''}")
    settle_it = int(info["settled_fields"].get("step", 0))
    frames = Frames(g, work)
    dd = work / DUMP_DIR
    atoms = walls = setup = None
    m = g.units.m
    # the fine chunks dump every n_h / per steps; the history is the protocol's rows
    rows = {round(t, 12) for t in (0.0, protocol.theta_end, *protocol.history_thetas(), *protocol.snapshot_thetas())}
    steps = [s for s in steps if round(planned[s], 12) in rows]
    for k, step in enumerate(steps):
        atoms = read_dump(dd / f"atoms.{step}.txt", 12)
        if setup is None:
            # store/state adds one increment when it is set up, before the first step: take it off
            setup = (atoms[:, 4:6] - 0.5 * dt * atoms[:, 7:9] / m) * dt
        pairs = read_dump(dd / f"pairs.{step}.txt", 4)
        walls = read_dump(dd / f"walls.{step}.txt", 5)
        ids = atoms[:, 0].astype(int)
        if len(ids) != g.scene.n_sites or not np.array_equal(ids, np.arange(1, g.scene.n_sites + 1)):
            raise FrameError(f"atom dump has {len(ids)} atoms, expected {g.scene.n_sites} (lost atoms?)")
        frames.add(RawFrame(
            theta=planned[step], alpha=step * omega * dt, iteration=settle_it + step, time=step * dt,
            rate=0.0 if k == 0 else omega,
            pos=fr.to_model(atoms[:, 2:4]), vel=fr.vec_to_model(atoms[:, 4:6]), omega=atoms[:, 6],
            rot=atoms[:, 9], pairs=pairs[:, :2].astype(np.int64) - 1,
            f_pair=-fr.vec_to_model(pairs[:, 2:4]),  # the dump's force acts on the first atom
            wall=walls[:, 0].astype(np.int64), wall_disk=walls[:, 1].astype(np.int64) - 1,
            f_wall=fr.vec_to_model(walls[:, 2:4]), wall_overlap=walls[:, 4],
            displacement=fr.vec_to_model(atoms[:, 10:12] - setup)))
    meta = frames.finish()
    if (dd / LOG).exists():  # whole or not at all (a full disk must not leave half a log)
        with open(dd / LOG, "rb") as src:
            infra.atomic_write(work / LOG, lambda fh: fh.write(src.read()), fsync=True)
    rot_s = info["seconds"] - info.get("settled_seconds", 0.0)
    meta.update(
        params=dict(L=scene.L, mu=scene.mu, kt=scene.kt, alpha0=scene.alpha0, phig=scene.phig,
                    rotating=scene.rotating, kw=g.kw, kw_from_scene=scene.kw is not None,
                    diameter=g.units.diameter, m=g.units.m, g=g.units.g, kn=g.units.kn),
        np=int(options.np), dt_settle=dt, dt=dt, dt_over_t0=dt / g.units.t0,
        settle_iterations=settle_it, settle_seconds=info.get("settled_seconds"),
        rotation_iterations=n_int * n_h, rotation_seconds=rot_s, total_seconds=info["seconds"],
        theta_tracked=n_int * n_h * omega * dt / g.rad_per_theta,
        theta_from_wall_orientation=(fitted_wall_angle(dg, atoms, walls) / g.rad_per_theta) if n_int else 0.0,
        liggghts_version=(info.get("version_fields") or {}).get("Version"), steps_per_history=n_h, omega=omega,
    )
    return meta
