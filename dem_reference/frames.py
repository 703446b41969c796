"""An engine's raw output, one frame per history angle, turned into the shared result: the
contact table, the history row (Coulomb ratio, wall torque, unbalanced force, kinetic
energy), and the checks that the run was the model's scene and stayed stable. Written once
for every engine: an engine only supplies ``RawFrame`` objects."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from linmodel.coulomb import AT_LIMIT, coulomb_ratio, robust_count
from linmodel.lattice import make_lattice
from linmodel.operators import prescribed_contacts

from . import fileformat as ff
from .geometry import Geometry


class FrameError(RuntimeError):
    """The engine's output is not the model's scene, or the run was unstable."""


# A contact "near" its Coulomb limit (the history's n_near): within this fraction of it, not
# yet at it. The events of the sliding phase show as contacts passing through this band.
NEAR_LIMIT = 0.03



@dataclasses.dataclass
class RawFrame:
    """One frame in the model's Cartesian frame and the DEM's units.

    pos, vel (n, 2); omega, rot (n,) per disk in lattice order; ``pairs`` (m, 2) lattice indices
    of touching disks with ``f_pair`` (m, 2) the force on the second; ``wall`` (w,) 0 (xi) or 1
    (eta), ``wall_disk`` (w,) lattice index, ``f_wall`` (w, 2) the force on the disk and
    ``wall_overlap`` (w,); ``alpha`` the turning wall's opening in rad; ``displacement``, where
    the engine integrates it itself, each disk's displacement since the first frame (free of the
    rounding of positions: the result's ``tracked_pos`` is the first frame's positions plus it)."""

    theta: float
    alpha: float
    iteration: int
    time: float
    rate: float
    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    rot: np.ndarray
    pairs: np.ndarray
    f_pair: np.ndarray
    wall: np.ndarray
    wall_disk: np.ndarray
    f_wall: np.ndarray
    wall_overlap: np.ndarray
    displacement: np.ndarray | None = None  # since the first frame, integrated by the engine (n, 2)
    held: int = 0  # iterations the wall stood still since the previous frame (a relaxing hold)


def pair_kinds(sites: np.ndarray, k1: np.ndarray, k2: np.ndarray):
    """Kind (``fileformat.KIND``) and label ``(i, j)`` of disk pairs: the lower site of a xi or
    eta contact, ``(min i, min j)`` of a diagonal (i+1,j)-(i,j+1) pair or of anything else."""
    i1, j1 = sites[k1, 0], sites[k1, 1]
    i2, j2 = sites[k2, 0], sites[k2, 1]
    di, dj = i2 - i1, j2 - j1
    kind = np.full(k1.shape, ff.KIND["other"])
    kind[(di == -dj) & (np.abs(di) == 1)] = ff.KIND["diag"]
    kind[(dj == 0) & (np.abs(di) == 1)] = ff.KIND["xi"]
    kind[(di == 0) & (np.abs(dj) == 1)] = ff.KIND["eta"]
    return kind, np.minimum(i1, i2), np.minimum(j1, j2)


class Frames:
    """Turns raw frames into the shared result in ``work``; ``add`` them in theta order."""

    def __init__(self, geometry: Geometry, work: Path):
        self.g = geometry
        self.work = Path(work)
        self.scene, self.protocol, self.units = geometry.scene, geometry.protocol, geometry.units
        self.sites = geometry.sites
        self.n = len(self.sites)
        self.grav = self.units.m * np.array(self.scene.gravity) * self.units.g
        self.snap_at = {round(t, 9) for t in self.protocol.snapshot_thetas()}
        self.history: list[dict] = []
        self.snapshots: list[dict] = []
        self.settled_max_shear = None
        L, sel = self.scene.L, self.sites
        wall_row = (sel[:, 1] == 0) if self.scene.rotating == "xi" else (sel[:, 0] == 0)
        self.wall_row = wall_row & (sel.sum(axis=1) > 0)  # the corner disk has lever 0
        on_wall = (sel[:, 0] == 0) | (sel[:, 1] == 0)
        self.free = ~on_wall if self.scene.walls == "fixed" else np.ones(len(sel), bool)
        # the contacts whose relative motion a fixed wall prescribes carry no Coulomb check
        lat = make_lattice(L)
        ci, cj = lat.contact_ij()
        pres = prescribed_contacts(lat, self.scene)
        self.prescribed = np.zeros((2, L + 1, L + 1), bool)
        self.prescribed[lat.is_eta[pres].astype(int), ci[pres], cj[pres]] = True
        # the contacts of the model's first slip's row, for the robust onset (a share of them at the limit)
        row = geometry.first_slip_row
        self.first_row = np.zeros((2, L + 1, L + 1), bool)
        self.first_row[lat.is_eta[row].astype(int), ci[row], cj[row]] = True
        # which of them have been at the limit at any history row so far: the model's robust onset
        # counts contacts that have slipped, not those sliding now, and a DEM contact that reached
        # its limit can fall back below it between rows
        self.row_ever = np.zeros_like(self.first_row)
        self.L = L

    # --- one frame ----------------------------------------------------------------------------
    def contacts(self, fr: RawFrame) -> np.ndarray:
        """The ``fileformat.CONTACT_FIELDS`` table of a frame."""
        g, pos = self.g, fr.pos
        k1, k2 = fr.pairs[:, 0].astype(np.int64), fr.pairs[:, 1].astype(np.int64)
        f2 = np.asarray(fr.f_pair, float)
        swap = k1 > k2  # the lower body id first; the force is then on the other one
        k1, k2 = np.where(swap, k2, k1), np.where(swap, k1, k2)
        f2 = np.where(swap[:, None], -f2, f2)
        d = pos[k2] - pos[k1]
        r = np.hypot(d[:, 0], d[:, 1])
        nrm = d / r[:, None]
        fn = np.einsum("ij,ij->i", f2, nrm)[:, None] * nrm
        delta = g.D - r
        cp = pos[k1] + nrm * (g.a - 0.5 * delta)[:, None]
        kind, ci, cj = pair_kinds(self.sites, k1, k2)
        disk = np.column_stack([k1 + ff.DISK_BODY0, k2 + ff.DISK_BODY0, kind, ci, cj, fn, f2 - fn, cp, nrm, delta])
        rows = [disk]
        for w, name in enumerate(("xi", "eta")):
            sel = fr.wall == w
            k = fr.wall_disk[sel].astype(np.int64)
            f = np.asarray(fr.f_wall, float)[sel]
            nw = g.wall_normal(name, fr.alpha)
            fnw = (f @ nw)[:, None] * nw
            dl = np.asarray(fr.wall_overlap, float)[sel]
            cpw = pos[k] - nw * (g.a - 0.5 * dl)[:, None]
            rows.append(np.column_stack([np.full(k.size, ff.WALL_BODY[name]), k + ff.DISK_BODY0,
                                         np.full(k.size, ff.KIND[name + "-wall"]), self.sites[k, 0], self.sites[k, 1],
                                         fnw, f - fnw, cpw, np.tile(nw, (k.size, 1)), dl]))
        return np.vstack(rows).reshape(-1, len(ff.CONTACT_FIELDS))

    def history_row(self, fr: RawFrame, c: np.ndarray) -> dict:
        u, g = self.units, self.g
        kind = c[:, 2]
        disk = kind <= ff.KIND["diag"]
        lattice = kind <= ff.KIND["eta"]
        checked = disk.copy()
        checked[lattice] = ~self.prescribed[kind[lattice].astype(int), c[lattice, 3].astype(int), c[lattice, 4].astype(int)]
        Fn = np.abs(np.einsum("ij,ij->i", c[checked, 5:7], c[checked, 11:13]))
        Ft = np.hypot(c[checked, 7], c[checked, 8])
        ratio = coulomb_ratio(-Fn, Ft, self.scene.mu, 1.0)
        at_limit = ratio >= 1 - AT_LIMIT
        is_xi = kind[checked] == ff.KIND["xi"]
        lat_checked = checked & lattice
        in_row = np.zeros(len(c), bool)
        in_row[lat_checked] = self.first_row[kind[lat_checked].astype(int), c[lat_checked, 3].astype(int),
                                             c[lat_checked, 4].astype(int)]
        hit = np.zeros(len(c), bool)  # the row's contacts at the limit now
        hit[checked] = at_limit & in_row[checked]
        n_row = int(hit.sum())
        self.row_ever[kind[hit].astype(int), c[hit, 3].astype(int), c[hit, 4].astype(int)] = True
        t_w, n_w = g.wall_frame(fr.alpha)
        turning = c[:, 2] == ff.KIND[self.scene.rotating + "-wall"]
        f_on_disk = c[turning, 5:7] + c[turning, 7:9]
        lever = (c[turning, 9:11] - g.pivot) @ t_w
        torque_wall = float((lever * (f_on_disk @ n_w)).sum())
        # the torque rebuilt from the disk-disk forces and gravity on the wall row: with stiff
        # walls the wall springs ring, the row's force balance does not
        k1, k2 = c[disk, 0].astype(np.int64) - ff.DISK_BODY0, c[disk, 1].astype(np.int64) - ff.DISK_BODY0
        f2 = c[disk, 5:7] + c[disk, 7:9]
        F = np.tile(self.grav, (self.n, 1))
        np.add.at(F, k2, f2)
        np.add.at(F, k1, -f2)
        row = self.wall_row
        torque_row = float((((fr.pos[row] - g.pivot) @ t_w) * (-(F[row] @ n_w))).sum())
        # unbalanced force: mean |net force| on a disk over the mean contact force
        Fall = F.copy()
        kw_ = c[~disk, 1].astype(np.int64) - ff.DISK_BODY0
        np.add.at(Fall, kw_, c[~disk, 5:7] + c[~disk, 7:9])
        fmag = np.hypot(c[:, 5] + c[:, 7], c[:, 6] + c[:, 8])
        mean_f = float(fmag.mean()) if fmag.size else 0.0
        free = self.free  # a fixed wall's particles are held by the wall: their net force is its reaction
        unbalanced = float(np.hypot(Fall[free, 0], Fall[free, 1]).mean() / mean_f) if mean_f > 0 else math.inf
        kinetic = float(0.5 * u.m * (fr.vel ** 2).sum() + 0.5 * g.inertia * (fr.omega ** 2).sum())
        unit_torque = u.m * u.g * u.diameter
        return dict(theta=fr.theta, max_ratio=float(ratio.max()) if ratio.size else 0.0,
                    n_sliding=int(at_limit.sum()), n_sliding_xi=int((at_limit & is_xi).sum()),
                    n_near=int(((ratio >= 1 - NEAR_LIMIT) & ~at_limit).sum()), n_row_at_limit=n_row,
                    n_row_ever_at_limit=int(self.row_ever.sum()),
                    torque_row=torque_row / unit_torque,
                    torque_wall=torque_wall / unit_torque, unbalanced=unbalanced, kinetic=kinetic,
                    n_contacts=int(disk.sum()), iteration=int(fr.iteration), rate=float(fr.rate), held=int(fr.held))

    def check_settled(self, c: np.ndarray):
        """The settled state holds exactly the model's contacts: L(L-1) lattice pairs, nothing
        else (diagonal pairs only if the protocol keeps them) and L disks on each wall."""
        kinds = c[:, 2].astype(int)
        L = self.L
        n_lat = int(((kinds == ff.KIND["xi"]) | (kinds == ff.KIND["eta"])).sum())
        # fixed walls hold their particles exactly one diameter apart: the 2(L-1) contacts along
        # them carry no force (the model's prescribed contacts), so the engine may drop them
        fixed = self.scene.walls == "fixed"
        low = L * (L - 1) - (2 * (L - 1) if fixed else 0)
        if not low <= n_lat <= L * (L - 1):
            raise FrameError(f"settled state has {n_lat} lattice contacts, expected L(L-1) = {L * (L - 1)}"
                             + (f" (at least {low} with fixed walls)" if fixed else ""))
        n_diag, n_other = int((kinds == ff.KIND["diag"]).sum()), int((kinds == ff.KIND["other"]).sum())
        if n_other or (not self.protocol.include_diagonal and n_diag):
            raise FrameError(f"settled state has contacts outside the model's lattice: {n_diag} diagonal, "
                             f"{n_other} other")
        for name in ("xi-wall", "eta-wall"):
            nw = int((kinds == ff.KIND[name]).sum())
            if nw != L and not fixed:  # fixed: the wall holds its particles itself
                raise FrameError(f"{name} carries {nw} particles, expected L = {L}")

    def check_stable(self, row: dict, c: np.ndarray, turning: bool):
        p, u = self.protocol, self.units
        bad = [q for q in ("unbalanced", "kinetic") if not math.isfinite(row[q])]
        if bad or not np.all(np.isfinite(c)):
            raise FrameError(f"DEM unstable at theta {row['theta']}: non-finite {bad or 'contact forces'}")
        if row["kinetic"] / self.n > p.max_kinetic * u.m * u.g * u.diameter:
            raise FrameError(f"DEM unstable at theta {row['theta']}: kinetic energy per particle "
                             f"{row['kinetic'] / self.n:.3g} > bound {p.max_kinetic:g} m g 2a (time step too large?)")
        if turning and row["unbalanced"] > p.max_unbalanced:
            raise FrameError(f"DEM unstable (rotation): unbalanced force {row['unbalanced']:.3g} > bound "
                             f"{p.max_unbalanced:g} at theta {row['theta']:.4f}")

    def add(self, fr: RawFrame):
        if len(fr.pos) != self.n:
            raise FrameError(f"a frame has {len(fr.pos)} disks, expected {self.n} (lost particles?)")
        c = self.contacts(fr)
        row = self.history_row(fr, c)
        first = not self.history
        self.check_stable(row, c, turning=not first)
        if first:
            self.check_settled(c)
            disk = c[:, 2] <= ff.KIND["diag"]
            self.settled_max_shear = float(np.abs(c[disk, 7:9]).max()) if disk.any() else 0.0
        self.history.append(row)
        if first:
            self.pos0 = fr.pos.copy()
        if round(fr.theta, 9) in self.snap_at:
            extra = {} if fr.displacement is None else dict(tracked_pos=self.pos0 + fr.displacement)
            name = ff.snapshot_name(len(self.snapshots))
            ff.write_snapshot(self.work / name, theta=fr.theta, alpha=fr.alpha, iteration=fr.iteration,
                              time=fr.time, contacts=c, body_id=np.arange(self.n) + ff.DISK_BODY0,
                              i=self.sites[:, 0], j=self.sites[:, 1], pos=fr.pos, refpos=self.g.ref_positions(),
                              rot=fr.rot, vel=fr.vel, wall_rot=self.g.spin * fr.alpha, **extra)
            self.snapshots.append({"theta": fr.theta, "file": name, "iteration": int(fr.iteration)})

    def finish(self) -> dict:
        """Write the history; the part of the meta that the frames determine."""
        ff.write_history(self.work / ff.HISTORY, self.history)
        return dict(snapshots=self.snapshots, settled_max_shear=self.settled_max_shear, kinds=ff.KIND,
                    first_row_size=int(self.first_row.sum()), robust_count=robust_count(self.first_row))
