"""Run a scene's LIGGGHTS deck: serial by default, ``mpirun -np N`` when asked, a wall-time
limit, loud failures with the engine's own message, instability checks, a cache keyed on
everything that determines the result, and the dumps turned into the shared on-disk format.

``run(scene, protocol, cache_dir, np=1)`` returns a directory with ``meta.json``,
``history.csv`` and ``snap_*.npz`` exactly as the YADE runner writes them (so
``dem_reference.reader.load`` reads either engine), plus the deck's input files and
``log.lammps``. ``meta['engine']`` is ``'liggghts'`` (the YADE meta has no such key).
"""
from __future__ import annotations

import collections
import hashlib
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np

from linmodel.scene import Scene

from .liggghts_deck import (BODY_OFFSET, DECK, DUMP_DIR, KIND, WALL_BODY, Geometry,
                            LiggghtsOptions, deck_params, input_texts, write_deck)
from .protocol import Protocol
from .runner import DEFAULT_CACHE, DEMError, TAIL_LINES

LIGGGHTS = os.environ.get("DEM_LIGGGHTS", "liggghts")
MPIRUN = os.environ.get("DEM_MPIRUN", "mpirun")
# The Debian binary is linked with Open MPI 4.1: even a serial run calls MPI_Init, which by
# default spawns an ``orted`` and listens on TCP on all interfaces (the tcp btl too). Serial
# runs are isolated singletons with shared-memory transports only: no listening socket.
SERIAL_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader"}
# With np > 1 the ranks talk through shared memory, but mpirun's own runtime keeps TCP
# listeners (out-of-band messages, confined to loopback here; its PMIx server binds all
# interfaces and cannot be switched off in 4.1: "oob ^tcp" and "ptl usock" refuse to start).
MPI_ARGS = ["--allow-run-as-root", "--mca", "btl", "self,vader", "--mca", "oob_tcp_if_include", "lo"]
HIST_KEYS = ["theta", "max_ratio", "n_sliding", "torque_row", "torque_wall", "unbalanced",
             "kinetic", "n_contacts", "iteration", "rate"]


def liggghts_available() -> bool:
    return shutil.which(LIGGGHTS) is not None


def mpirun_available() -> bool:
    return shutil.which(MPIRUN) is not None


def run_key(scene: Scene, protocol: Protocol, options: LiggghtsOptions | None = None, np_: int = 1) -> str:
    """Hash of scene, protocol, options, process count and every input file's text."""
    options = options or LiggghtsOptions()
    blob = json.dumps({"scene": scene.to_dict(), "protocol": protocol.to_dict(),
                       "options": options.to_dict(), "np": int(np_),
                       "inputs": input_texts(scene, protocol, options)}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def result_dir(scene: Scene, protocol: Protocol, cache_dir=None, options=None, np_: int = 1) -> Path:
    # absolute: the engine runs in its own working directory, so a relative cache would dangle
    cache_dir = (Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE).resolve()
    return cache_dir / f"liggghts-L{scene.L}-np{int(np_)}-{run_key(scene, protocol, options, np_)}"


def cached_result(scene, protocol, cache_dir=None, options=None, np_: int = 1):
    from .runner import check_results

    path = result_dir(scene, protocol, cache_dir, options, np_)
    try:
        check_results(path, protocol)
    except DEMError:
        return None
    return path


# --- running the engine ---------------------------------------------------------------------
def command(np_: int = 1, deck: str = DECK) -> list:
    base = [LIGGGHTS, "-in", deck, "-log", "none"]
    if int(np_) <= 1:
        return base
    if not mpirun_available():
        raise DEMError(f"np = {np_} needs {MPIRUN} (apt-get install -y openmpi-bin)")
    return [MPIRUN, *MPI_ARGS, "-np", str(int(np_)), *base]


def execute(work: Path, *, np_: int = 1, wall_time_limit: float = 1800.0, progress: bool = True,
            deck: str = DECK) -> dict:
    """Run the deck in ``work``; returns timings parsed from its marker lines. DEMError on a
    non-zero exit, a ``DEM_ERROR`` line (the deck's own checks), a LIGGGHTS ``ERROR`` line or a
    timeout, with the last output lines."""
    cmd = command(np_, deck)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if int(np_) <= 1:
        env.update(SERIAL_ENV)
    env.pop("DISPLAY", None)
    tail = collections.deque(maxlen=TAIL_LINES)
    info = {"errors": []}
    t0 = time.time()
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                cwd=str(work), start_new_session=True)
    except OSError as e:
        raise DEMError(f"could not start LIGGGHTS ({' '.join(cmd)}): {e}") from None

    def stream():
        for raw in proc.stdout:
            line = raw.decode(errors="replace").rstrip("\n").replace("\0", "")
            tail.append(line)
            if line.startswith("DEM_SETTLED"):
                info["settle_seconds"] = time.time() - t0
                m = re.search(r"step=(\d+)", line)
                info["settle_iterations"] = int(m.group(1)) if m else None
            elif line.startswith("DEM_SCENE"):
                info["start_seconds"] = time.time() - t0
            elif line.startswith("DEM_ERROR") or line.startswith("ERROR"):
                info["errors"].append(line)
            elif line.startswith("LIGGGHTS (Version"):
                info["version"] = line
            if progress and line.startswith(("DEM_PROGRESS", "DEM_SETTLED", "DEM_DONE", "DEM_ERROR", "ERROR")):
                print(f"[liggghts {time.time() - t0:7.1f}s] {line}", file=sys.stderr, flush=True)

    reader = threading.Thread(target=stream, daemon=True)
    reader.start()
    try:
        code = proc.wait(timeout=wall_time_limit)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # our own child's process group, by its id
        proc.wait()
        reader.join(5)
        raise DEMError(f"LIGGGHTS run exceeded the wall-time limit of {wall_time_limit:.0f} s "
                       f"({work / deck}).\n--- last output ---\n" + "\n".join(tail)) from None
    reader.join(10)
    proc.stdout.close()
    info["seconds"] = time.time() - t0
    if code != 0 or info["errors"]:
        first = info["errors"][0] if info["errors"] else f"exit code {code}"
        raise DEMError(f"LIGGGHTS run failed ({first}; exit code {code}; {work / deck}).\n"
                       "--- last output ---\n" + "\n".join(tail))
    if "settle_seconds" not in info:
        raise DEMError(f"LIGGGHTS ended without settling ({work / deck}).\n--- last output ---\n"
                       + "\n".join(tail))
    return info


def run(scene: Scene, protocol: Protocol | None = None, cache_dir=None, *, np: int = 1,
        options: LiggghtsOptions | None = None, progress: bool = True, force: bool = False,
        keep_dumps: bool = False) -> Path:
    """Run (or reuse) the LIGGGHTS experiment of ``scene``; the result directory."""
    protocol = protocol or Protocol()
    options = options or LiggghtsOptions()
    np_ = int(np)
    if not liggghts_available():
        raise DEMError(f"LIGGGHTS not found ({LIGGGHTS}): apt-get install -y liggghts")
    params = deck_params(scene, protocol, options)   # DeckError early for unsupported requests
    final = result_dir(scene, protocol, cache_dir, options, np_)
    if not force and cached_result(scene, protocol, cache_dir, options, np_) is not None:
        if progress:
            print(f"[liggghts] cached: {final}", file=sys.stderr, flush=True)
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    work = final.with_name(final.name + f".running-{os.getpid()}")
    if work.exists():
        shutil.rmtree(work)
    write_deck(scene, protocol, work, options)
    (work / "request.json").write_text(json.dumps(
        {"scene": scene.to_dict(), "protocol": protocol.to_dict(), "options": options.to_dict(),
         "np": np_, "key": run_key(scene, protocol, options, np_)}, indent=1, sort_keys=True))
    info = execute(work, np_=np_, wall_time_limit=protocol.wall_time_limit, progress=progress)
    try:
        meta = postprocess(work, scene, protocol, options, params, info, np_)
    except DEMError as e:
        raise DEMError(f"{e} (work directory kept: {work})") from None
    if not keep_dumps:
        for f in (work / DUMP_DIR).glob("*.txt"):
            f.unlink()
    meta["wall_seconds"] = info["seconds"]
    _save_json(work / "meta.json", meta)
    if final.exists():
        shutil.rmtree(final)
    work.rename(final)
    return final


# --- dumps -> shared format -------------------------------------------------------------------
def _read_dump(path: Path, ncol: int) -> np.ndarray:
    with open(path) as f:
        lines = f.readlines()
    rows = [ln for ln in lines[9:] if ln.strip()]
    if not rows:
        return np.zeros((0, ncol))
    arr = np.loadtxt(rows, ndmin=2)
    if arr.shape[1] != ncol:
        raise DEMError(f"{path}: {arr.shape[1]} columns, expected {ncol}")
    return arr


def _frames(work: Path):
    steps = sorted(int(m.group(1)) for p in (work / DUMP_DIR).glob("atoms.*.txt")
                   if (m := re.match(r"atoms\.(\d+)\.txt$", p.name)))
    return steps


def _save_json(path, obj):
    tmp = Path(str(path) + ".part")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True))
    tmp.replace(path)


def _save_npz(path, **arrays):
    tmp = Path(str(path) + ".part")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    tmp.replace(path)


class _Post:
    def __init__(self, g: Geometry, params: dict):
        self.g = g
        self.p = params
        sc = g.scene
        self.sites = g.sites
        self.ij = np.array(self.sites)
        self.n = len(self.sites)
        self.ref = g.ref_positions()
        self.fr = g.frame
        u = g.protocol.units
        self.m, self.I, self.a, self.D = u.m, g.inertia, g.a, u.diameter
        self.grav = self.m * u.g * np.array(sc.gravity)
        self.mu = sc.mu

    def classify(self, k1, k2):
        """Contact kind and the model's label (lower site) of two lattice indices."""
        (i1, j1), (i2, j2) = self.sites[k1], self.sites[k2]
        di, dj = i2 - i1, j2 - j1
        if dj == 0 and abs(di) == 1:
            return KIND["xi"], min(i1, i2), j1
        if di == 0 and abs(dj) == 1:
            return KIND["eta"], i1, min(j1, j2)
        if di == -dj and abs(di) == 1:
            return KIND["diag"], min(i1, i2), min(j1, j2)
        return KIND["other"], min(i1, i2), min(j1, j2)

    def frame(self, atoms, pairs, walls, alpha):
        g, fr = self.g, self.fr
        ids = atoms[:, 0].astype(int)
        if len(ids) != self.n or not np.array_equal(ids, np.arange(1, self.n + 1)):
            raise DEMError(f"atom dump has {len(ids)} atoms, expected {self.n} (lost atoms?)")
        pos = fr.to_model(atoms[:, 2:4])
        vel = fr.vec_to_model(atoms[:, 4:6])
        omz = atoms[:, 6]
        rot = atoms[:, 9]
        rows = []
        F = np.tile(self.grav, (self.n, 1))      # net force on every disk, gravity included
        fmag = []
        # disk-disk: the dump's force acts on the first atom
        k1, k2 = pairs[:, 0].astype(int) - 1, pairs[:, 1].astype(int) - 1
        f1 = fr.vec_to_model(pairs[:, 2:4])
        d = pos[k2] - pos[k1]
        r = np.hypot(d[:, 0], d[:, 1])
        nrm = d / r[:, None]
        f2 = -f1
        fn_mag = np.einsum("ij,ij->i", f2, nrm)
        fn = fn_mag[:, None] * nrm
        fs = f2 - fn
        delta = self.D - r
        cp = pos[k1] + nrm * (self.a - 0.5 * delta)[:, None]
        np.add.at(F, k1, f1)
        np.add.at(F, k2, f2)
        for r_ in range(len(k1)):
            kind, ci, cj = self.classify(k1[r_], k2[r_])
            rows.append([k1[r_] + 1 + BODY_OFFSET, k2[r_] + 1 + BODY_OFFSET, kind, ci, cj,
                         fn[r_, 0], fn[r_, 1], fs[r_, 0], fs[r_, 1], cp[r_, 0], cp[r_, 1],
                         nrm[r_, 0], nrm[r_, 1], delta[r_]])
        fmag.extend(np.hypot(f1[:, 0], f1[:, 1]))
        # disk-wall: mesh 0 is the xi-wall, 1 the eta-wall; the force acts on the disk
        wall_rows = []
        for mesh, name in ((0, "xi"), (1, "eta")):
            sel = walls[:, 0].astype(int) == mesh
            kw_ = walls[sel, 1].astype(int) - 1
            fw = fr.vec_to_model(walls[sel, 2:4])
            dl = walls[sel, 4]
            nw = g.wall_normal(name, alpha)
            fnw = (fw @ nw)[:, None] * nw
            fsw = fw - fnw
            cpw = pos[kw_] - nw * (self.a - 0.5 * dl)[:, None]
            np.add.at(F, kw_, fw)
            fmag.extend(np.hypot(fw[:, 0], fw[:, 1]))
            for q in range(len(kw_)):
                i, j = self.sites[kw_[q]]
                wall_rows.append([WALL_BODY[name], kw_[q] + 1 + BODY_OFFSET, KIND[name + "-wall"], i, j,
                                  fnw[q, 0], fnw[q, 1], fsw[q, 0], fsw[q, 1], cpw[q, 0], cpw[q, 1],
                                  nw[0], nw[1], dl[q]])
        contacts = np.array(rows + wall_rows, dtype=float).reshape(-1, 14)
        # history measures (as the YADE script's)
        fs_mag = np.hypot(fs[:, 0], fs[:, 1])
        ratio = fs_mag / (self.mu * np.maximum(np.abs(fn_mag), 1e-300)) if self.mu > 0 else np.zeros_like(fs_mag)
        t_w, n_w = g.wall_frame(alpha)
        pivot = g.pivot
        rot_wall = g.scene.rotating
        wsel = contacts[:, 2] == KIND[rot_wall + "-wall"]
        f_on_disk = contacts[wsel, 5:7] + contacts[wsel, 7:9]
        lever = (contacts[wsel, 9:11] - pivot) @ t_w
        torque_wall = float((lever * (f_on_disk @ n_w)).sum()) / (self.m * g.protocol.units.g * self.D)
        # torque from the disk-disk forces (and gravity) on the wall row
        Fdd = np.tile(self.grav, (self.n, 1))
        np.add.at(Fdd, k1, f1)
        np.add.at(Fdd, k2, f2)
        row_sel = (self.ij[:, 1] == 0) if rot_wall == "xi" else (self.ij[:, 0] == 0)
        row_sel &= (self.ij.sum(axis=1) > 0)
        torque_row = float((((pos[row_sel] - pivot) @ t_w) * (-(Fdd[row_sel] @ n_w))).sum())
        torque_row /= self.m * g.protocol.units.g * self.D
        mean_f = float(np.mean(fmag)) if fmag else 0.0
        unbalanced = float(np.mean(np.hypot(F[:, 0], F[:, 1])) / mean_f) if mean_f > 0 else float("inf")
        kinetic = float(0.5 * self.m * (vel ** 2).sum() + 0.5 * self.I * (omz ** 2).sum())
        hist = dict(max_ratio=float(ratio.max()) if ratio.size else 0.0,
                    n_sliding=int((ratio >= 1 - 1e-6).sum()), torque_row=torque_row,
                    torque_wall=torque_wall, unbalanced=unbalanced, kinetic=kinetic,
                    n_contacts=int(len(k1)))
        return contacts, pos, vel, rot, hist

    def wall_angle(self, walls, atoms):
        """The turning wall's opening in rad, fitted to the engine's own disk-wall overlaps."""
        g, fr = self.g, self.fr
        mesh = 0 if g.scene.rotating == "xi" else 1
        sel = walls[:, 0].astype(int) == mesh
        k = walls[sel, 1].astype(int) - 1
        p = atoms[k, 2:4]                       # engine frame: pivot at the origin
        n0 = g.wall_dirs(g.scene.rotating)[1] @ fr.R.T
        dn = g.spin * np.array([-n0[1], n0[0]])
        c = p @ dn
        b = self.a - walls[sel, 4] - p @ n0
        return float((c @ b) / (c @ c)) if (c @ c) > 0 else float("nan")


def postprocess(work: Path, scene, protocol, options, params, info, np_) -> dict:
    g = Geometry(scene, protocol, options)
    post = _Post(g, params)
    n_h, omega, n_int, snaps = g.turning_plan()
    steps = _frames(work)
    expected = [k * n_h for k in range(n_int + 1)]
    if steps != expected:
        missing = sorted(set(expected) - set(steps))
        raise DEMError(f"LIGGGHTS dumps incomplete in {work / DUMP_DIR}: missing steps {missing[:5]}"
                       f"{'...' if len(missing) > 5 else ''}")
    h = protocol.history_dtheta
    dt = params["dt"]
    settle_it = info.get("settle_iterations") or 0
    history, snap_meta = [], []
    snap_at = {0: 0.0, **snaps}
    L = scene.L
    last = None
    for k, step in enumerate(steps):
        dd = work / DUMP_DIR
        atoms = _read_dump(dd / f"atoms.{step}.txt", 10)
        pairs = _read_dump(dd / f"pairs.{step}.txt", 4)
        walls = _read_dump(dd / f"walls.{step}.txt", 5)
        theta = k * h if k < n_int else protocol.theta_end
        alpha = step * omega * dt
        contacts, pos, vel, rot, row = post.frame(atoms, pairs, walls, alpha)
        row.update(theta=theta, iteration=settle_it + step, rate=0.0 if k == 0 else omega)
        bad = [q for q in ("unbalanced", "kinetic") if not math.isfinite(row[q])]
        if bad or not np.all(np.isfinite(contacts)):
            raise DEMError(f"DEM unstable at theta {theta}: non-finite {bad or 'contact forces'}")
        if row["kinetic"] / post.n > protocol.max_kinetic * g.protocol.units.m * g.protocol.units.g * g.D:
            raise DEMError(f"DEM unstable at theta {theta}: kinetic energy per particle "
                           f"{row['kinetic'] / post.n:.3g} > bound {protocol.max_kinetic:g} m g 2a "
                           "(time step too large?)")
        if k > 0 and row["unbalanced"] > protocol.max_unbalanced:
            raise DEMError(f"DEM unstable (rotation): unbalanced force {row['unbalanced']:.3g} > bound "
                           f"{protocol.max_unbalanced:g} at theta {theta:.4f}")
        if k == 0:
            kinds = contacts[:, 2].astype(int)
            n_lat = int(((kinds == 0) | (kinds == 1)).sum())
            if n_lat != L * (L - 1):
                raise DEMError(f"settled state has {n_lat} lattice contacts, expected L(L-1) = {L * (L - 1)}")
            if (kinds == KIND["other"]).any() or (not protocol.include_diagonal and (kinds == KIND["diag"]).any()):
                raise DEMError(f"settled state has contacts outside the model's lattice: "
                               f"{(kinds == 2).sum()} diagonal, {(kinds == 5).sum()} other")
            for kname in ("xi-wall", "eta-wall"):
                nw = int((kinds == KIND[kname]).sum())
                if nw != L:
                    raise DEMError(f"{kname} carries {nw} particles, expected L = {L}")
            row0_ft = float(np.abs(contacts[kinds <= 2][:, 7:9]).max()) if n_lat else 0.0
        history.append(row)
        if k in snap_at:
            name = "snap_%03d.npz" % len(snap_meta)
            _save_npz(work / name, theta=snap_at[k], alpha=alpha, iteration=settle_it + step,
                      time=step * dt, contacts=contacts, body_id=np.arange(post.n) + 1 + BODY_OFFSET,
                      i=post.ij[:, 0], j=post.ij[:, 1], pos=pos, refpos=post.ref, rot=rot, vel=vel,
                      wall_rot=g.spin * alpha)
            snap_meta.append({"theta": snap_at[k], "file": name, "iteration": settle_it + step})
        last = (atoms, walls, alpha)
    arr = np.array([[r[q] for q in HIST_KEYS] for r in history], dtype=float)
    np.savetxt(work / "history.csv", arr, delimiter=",", header=",".join(HIST_KEYS), comments="", fmt="%.10g")
    atoms, walls, alpha = last
    fitted = post.wall_angle(walls, atoms)
    log = work / DUMP_DIR / "log.lammps"
    if log.exists():
        shutil.copy(log, work / "log.lammps")
    rot_s = info["seconds"] - info.get("settle_seconds", 0.0)
    return dict(
        status="done", engine="liggghts", run_id=uuid.uuid4().hex, params=params, np=np_,
        dt_settle=dt, dt=dt, dt_over_t0=dt / g.protocol.units.t0,
        settle_iterations=settle_it, settle_seconds=info.get("settle_seconds"),
        rotation_iterations=n_int * n_h, rotation_seconds=rot_s, total_seconds=info["seconds"],
        snapshots=snap_meta, theta_tracked=n_int * n_h * omega * dt / g.rad_per_theta,
        theta_from_wall_orientation=(fitted / g.rad_per_theta) if n_int else 0.0,
        settled_max_shear=row0_ft, liggghts_version=info.get("version"), kinds=KIND,
    )


def main(argv=None):
    """``python -m dem_reference.liggghts_runner --L 10 --theta-end 3 --np 2``: run, print a summary."""
    import argparse

    from .reader import load

    ap = argparse.ArgumentParser(prog="python -m dem_reference.liggghts_runner", description=main.__doc__)
    ap.add_argument("--L", type=int, default=30)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--kw", type=float, default=None)
    ap.add_argument("--rotating", choices=("xi", "eta"), default="xi")
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--snapshots", type=str, default=None)
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--rate", type=float, default=None)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args(argv)
    scene = Scene(L=a.L, mu=a.mu, kw=a.kw, rotating=a.rotating)
    snaps = (tuple(float(t) for t in a.snapshots.split(",") if t.strip()) if a.snapshots is not None
             else tuple(t for t in Protocol().snapshots if t <= a.theta_end))
    prot = Protocol(theta_end=a.theta_end, snapshots=snaps)
    try:
        path = run(scene, prot, a.cache, np=a.np, options=LiggghtsOptions(rate=a.rate), force=a.force)
    except DEMError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    r = load(path)
    print(json.dumps({"path": str(path), "onset_theta": r.onset(), "wall_seconds": r.meta.get("wall_seconds"),
                      "settle_seconds": r.meta["settle_seconds"], "theta_tracked": r.meta["theta_tracked"],
                      "theta_from_wall_orientation": r.meta["theta_from_wall_orientation"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
