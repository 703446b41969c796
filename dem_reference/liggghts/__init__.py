"""LIGGGHTS 3.8 (Debian's ``liggghts``) behind the engine interface: a deck with its data file
and wall meshes, run serially (an isolated MPI singleton, no network port) or under
``mpirun -np N``, its dumps read back frame by frame."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..engine import Engine
from ..frames import FrameError, Frames, RawFrame
from ..geometry import Geometry
from .deck import DATA, DECK, DUMP_DIR, check, input_texts
from .layout import DeckGeometry
from .options import DeckError, LiggghtsOptions

LIGGGHTS = os.environ.get("DEM_LIGGGHTS", "liggghts")
MPIRUN = os.environ.get("DEM_MPIRUN", "mpirun")
# The Debian binary is linked with Open MPI 4.1: even a serial run calls MPI_Init, which by
# default spawns an ``orted`` and listens on TCP on all interfaces (the tcp btl too). Serial
# runs are isolated singletons with shared-memory transports only: no listening socket.
SERIAL_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader"}
# With np > 1 the ranks talk through shared memory, but mpirun's own runtime (ORTE) keeps TCP
# listeners for its out-of-band messages, and Open MPI 4.1 binds them to INADDR_ANY and
# in6addr_any whatever the MCA parameters say (oob_tcp_if_include only chooses the addresses
# it advertises; "oob ^tcp" leaves no transport and mpirun refuses to start). Only its PMIx
# tool listener is on 127.0.0.1. So mpirun runs in a private network namespace holding
# nothing but the loopback interface: 0.0.0.0 there is 127.0.0.1, and nothing it opens is
# reachable from outside (tests/test_dem_liggghts.py reads the addresses in its namespace).
MPI_ARGS = ["--allow-run-as-root", "--mca", "btl", "self,vader", "--mca", "oob_tcp_if_include", "lo"]
UNSHARE = os.environ.get("DEM_UNSHARE", "unshare")
# ``ip`` (iproute2) brings the new namespace's loopback up; mpirun then replaces the shell
LOOPBACK_ONLY = [UNSHARE, "--net", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh"]


def private_network_available() -> str | None:
    """None if a private network namespace can be made here (root, or user namespaces), else why not."""

    if shutil.which(UNSHARE) is None or shutil.which("ip") is None:
        return "needs unshare (util-linux) and ip (iproute2)"
    try:
        r = subprocess.run([*LOOPBACK_ONLY, "true"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"unshare --net failed: {e}"
    return None if r.returncode == 0 else f"unshare --net failed: {r.stderr.strip() or r.returncode}"


def liggghts_available() -> bool:
    return shutil.which(LIGGGHTS) is not None


def mpirun_available() -> bool:
    return shutil.which(MPIRUN) is not None


def read_dump(path: Path, ncol: int) -> np.ndarray:
    """The rows of one LIGGGHTS dump file (after its 9 header lines)."""
    with open(path) as f:
        rows = [ln for ln in f.readlines()[9:] if ln.strip()]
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


class LiggghtsEngine(Engine):
    name = "liggghts"
    title = "LIGGGHTS"
    packages = ("liggghts", "openmpi-bin")
    write_command = "write-deck"
    Options = LiggghtsOptions
    progress_prefixes = ("DEM_PROGRESS", "DEM_SETTLED", "DEM_DONE", "DEM_ERROR", "ERROR")
    error_prefixes = ("DEM_ERROR", "ERROR")
    markers = {"settled": "DEM_SETTLED", "version": "LIGGGHTS (Version"}

    def available(self) -> bool:
        return liggghts_available()

    def fully_installed(self) -> bool:
        return liggghts_available() and mpirun_available()

    def comparison_protocol(self, base, rate_factor, scene=None):
        # One rate throughout (the deck has no state-driven rate): the default one. With the
        # displacement accumulators and the dither, slower rates add no accuracy
        # (docs/dem_protocol.md).
        return base.replace(rate_elastic=None)

    def check(self, scene, protocol, options):
        check(scene, protocol, options)
        if options.np > 1 and not mpirun_available():
            raise DeckError(f"np = {options.np} needs {MPIRUN}: apt-get install -y openmpi-bin")
        if options.np > 1 and (why := private_network_available()):
            raise DeckError(f"np = {options.np} runs mpirun in a private network namespace (its runtime "
                            f"listens on every interface otherwise), which this machine refuses: {why}")

    def inputs(self, scene, protocol, options):
        return input_texts(scene, protocol, options)

    def write_inputs(self, scene, protocol, options, directory):
        main = super().write_inputs(scene, protocol, options, directory)
        (Path(directory) / DUMP_DIR).mkdir(exist_ok=True)  # the deck writes its log and dumps there
        return main

    def command(self, work, options):
        base = [LIGGGHTS, "-in", DECK, "-log", "none"]
        if options.np <= 1:
            return base
        return [*LOOPBACK_ONLY, MPIRUN, *MPI_ARGS, "-np", str(int(options.np)), *base]

    def env(self, options):
        return SERIAL_ENV if options.np <= 1 else {}

    def cache_tag(self, options) -> str:
        return f"np{int(options.np)}"

    def collect(self, work, scene, protocol, options, info):
        if "settled_seconds" not in info:
            raise FrameError(f"LIGGGHTS ended without settling ({work / DECK})")
        g = Geometry(scene, protocol)
        dg = DeckGeometry(g, options)
        fr = dg.frame
        n_h, omega, n_int, _ = dg.turning_plan()
        dt = dg.dt()
        steps = dump_steps(work)
        expected = [k * n_h for k in range(n_int + 1)]
        if steps != expected:
            missing = sorted(set(expected) - set(steps))
            raise FrameError(f"LIGGGHTS dumps incomplete in {work / DUMP_DIR}: missing steps {missing[:5]}"
                             f"{'...' if len(missing) > 5 else ''}")
        settle_it = int(info["settled_fields"].get("step", 0))
        frames = Frames(g, work)
        dd = work / DUMP_DIR
        atoms = walls = setup = None
        m = g.units.m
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
                theta=k * protocol.history_dtheta if k < n_int else protocol.theta_end,
                alpha=step * omega * dt, iteration=settle_it + step, time=step * dt,
                rate=0.0 if k == 0 else omega,
                pos=fr.to_model(atoms[:, 2:4]), vel=fr.vec_to_model(atoms[:, 4:6]), omega=atoms[:, 6],
                rot=atoms[:, 9], pairs=pairs[:, :2].astype(np.int64) - 1,
                f_pair=-fr.vec_to_model(pairs[:, 2:4]),  # the dump's force acts on the first atom
                wall=walls[:, 0].astype(np.int64), wall_disk=walls[:, 1].astype(np.int64) - 1,
                f_wall=fr.vec_to_model(walls[:, 2:4]), wall_overlap=walls[:, 4],
                displacement=fr.vec_to_model(atoms[:, 10:12] - setup)))
        meta = frames.finish()
        if (dd / "log.lammps").exists():
            shutil.copy(dd / "log.lammps", work / "log.lammps")
        for f in dd.glob("*.txt"):
            f.unlink()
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


ENGINE = LiggghtsEngine()

__all__ = ["ENGINE", "LiggghtsEngine", "LiggghtsOptions", "DeckError", "liggghts_available", "mpirun_available",
           "DATA", "DECK", "private_network_available"]
