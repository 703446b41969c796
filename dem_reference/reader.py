"""A finished DEM run as pandas tables in the model's vocabulary and units.

Units: forces in ``m g``, positions in ``2a``, displacements in ``m g / k_n``, rotations in
rad (``rot``) and as the model's ``Phi`` (``2a Phi`` in ``m g / k_n``). Every table carries
``attrs['scene']`` (a ``linmodel.Scene``), ``attrs['units']`` (``dem_reference.Units``),
``attrs['theta']`` and ``attrs['kw']`` (the DEM wall stiffness in ``k_n``).

Sign conventions of the contact table (one row per lattice contact, in linmodel's contact
order: xi contacts then eta contacts, each labelled by its lower site ``(i, j)``):

* ``Fn``  normal force, **compressive positive** (the model's ``N = -Fn``);
* ``Ft``  tangential force on the lower site along the contact's tangent, which is
  ``xi_perp`` for a xi contact and ``eta_perp`` for an eta contact in the reference
  geometry (rotated with the contact): the model's ``k_t T`` (so ``T = Ft / k_t``);
* ``fx, fy`` the whole contact force on the lower site (Cartesian);
* ``cx, cy`` contact point, ``nx, ny`` unit normal from the lower to the upper site;
* ``present`` False where the contact has opened (forces are then 0);
* diagonal rows (``dir = 'diag'``, only with ``Protocol(include_diagonal=True)``) are labelled
  by ``(i, j)`` for the pair ``(i+1,j)-(i,j+1)``; their "lower site" is ``(i+1, j)``;
* ``ratio`` ``|F_t| / (mu F_n)``, ``sliding`` ratio at 1 (to ``linmodel.coulomb.AT_LIMIT``).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd

from linmodel.coulomb import AT_LIMIT, coulomb_ratio, onset_from_ratio_history
from linmodel.lattice import make_lattice
from linmodel.scene import Scene

from .fileformat import KIND, META, WALL_BODY, check_manifest
from .units import Units

DIRS = {KIND["xi"]: "xi", KIND["eta"]: "eta", KIND["diag"]: "diag"}
WALLS = {KIND["xi-wall"]: "xi", KIND["eta-wall"]: "eta"}
CONTACT_COLUMNS = ["i", "j", "dir", "present", "Fn", "Ft", "fx", "fy", "cx", "cy", "nx", "ny",
                   "overlap", "ratio", "sliding"]
WALL_COLUMNS = ["wall", "i", "j", "Fn", "Ft", "cx", "cy", "nx", "ny", "overlap"]
BODY_COLUMNS = ["i", "j", "x", "y", "ux", "uy", "rot", "Phi", "vx", "vy"]


@dataclasses.dataclass
class DemRun:
    """One run directory: ``meta``, ``scene``, ``units``, the snapshot thetas and tables."""

    path: Path
    meta: dict
    scene: Scene
    units: Units
    kw: float

    @property
    def thetas(self) -> list:
        return [s["theta"] for s in self.meta["snapshots"]]

    def _file(self, theta: float) -> Path:
        for s in self.meta["snapshots"]:
            if abs(s["theta"] - theta) < 1e-9:
                return self.path / s["file"]
        raise KeyError(f"no snapshot at theta = {theta}; have {self.thetas}")

    def _attrs(self, df, theta):
        df.attrs.update(scene=self.scene, units=self.units, theta=float(theta), kw=self.kw,
                        path=str(self.path))
        return df

    def _raw(self, theta):
        return np.load(self._file(theta))

    def _split(self, theta):
        d = self._raw(theta)
        c = d["contacts"]
        u = self.units
        id1, id2, kind = c[:, 0].astype(int), c[:, 1].astype(int), c[:, 2].astype(int)
        fn_vec, fs_vec = c[:, 5:7], c[:, 7:9]
        normal = c[:, 11:13]
        return d, c, id1, id2, kind, fn_vec, fs_vec, normal, u

    def contacts(self, theta: float = 0.0) -> pd.DataFrame:
        """Disk-disk contacts in linmodel's order (diagonal ones appended, if the run kept them)."""
        d, c, id1, id2, kind, fn_vec, fs_vec, normal, u = self._split(theta)
        sc = self.scene
        lat = make_lattice(sc.L)
        ci, cj = lat.contact_ij()
        body_ij = {int(b): (int(i), int(j)) for b, i, j in zip(d["body_id"], d["i"], d["j"])}
        rows = {}
        for r in np.nonzero(kind <= 2)[0]:
            k = kind[r]
            key = (DIRS[k], int(c[r, 3]), int(c[r, 4]))
            # which body is the lower site: force on id2 is normalForce + shearForce
            lower = body_ij[id1[r]] == key[1:] if k != 2 else body_ij[id1[r]][0] > body_ij[id2[r]][0]
            s = -1.0 if lower else 1.0
            n_lu = -normal[r] if not lower else normal[r]  # normal from lower to upper site
            f_low = s * (fn_vec[r] + fs_vec[r])
            fs_low = s * fs_vec[r]
            # tangent: xi_perp = +90 deg from xi, eta_perp = -90 deg from eta
            t = np.array([-n_lu[1], n_lu[0]]) if k == 0 else np.array([n_lu[1], -n_lu[0]])
            Fn = float(fn_vec[r] @ normal[r])
            Ft = float(fs_low @ t)
            ratio = float(coulomb_ratio(-abs(Fn), np.hypot(*fs_vec[r]), sc.mu, 1.0))
            rows[key] = [True, Fn / u.force, Ft / u.force, f_low[0] / u.force, f_low[1] / u.force,
                         c[r, 9] / u.diameter, c[r, 10] / u.diameter, n_lu[0], n_lu[1],
                         c[r, 13] / u.displacement, ratio, ratio >= 1 - AT_LIMIT]
        out = []
        for k in range(lat.n_contacts):
            key = ("eta" if lat.is_eta[k] else "xi", int(ci[k]), int(cj[k]))
            v = rows.pop(key, None)
            if v is None:
                v = [False, 0.0, 0.0, 0.0, 0.0, np.nan, np.nan, np.nan, np.nan, 0.0, 0.0, False]
            out.append([key[1], key[2], key[0]] + v)
        for key, v in sorted(rows.items()):  # diagonal contacts, if the protocol kept them
            out.append([key[1], key[2], key[0]] + v)
        df = pd.DataFrame(out, columns=CONTACT_COLUMNS)
        df["dir"] = df["dir"].astype("category")
        return self._attrs(df, theta)

    def wall_contacts(self, theta: float = 0.0) -> pd.DataFrame:
        """Disk-wall contacts: ``wall`` in {'xi','eta'}, the particle's ``(i, j)``, ``Fn``
        compressive positive (the wall's push into the lattice), ``nx, ny`` from wall to disk."""
        d, c, id1, id2, kind, fn_vec, fs_vec, normal, u = self._split(theta)
        out = []
        for r in np.nonzero(kind >= 3)[0]:
            if kind[r] not in WALLS:
                continue
            wall_is_1 = id1[r] in WALL_BODY.values()
            n_wd = normal[r] if wall_is_1 else -normal[r]
            f_disk = (fn_vec[r] + fs_vec[r]) * (1.0 if wall_is_1 else -1.0)
            t = np.array([-n_wd[1], n_wd[0]])
            out.append([WALLS[kind[r]], int(c[r, 3]), int(c[r, 4]), float(f_disk @ n_wd) / u.force,
                        float(f_disk @ t) / u.force, c[r, 9] / u.diameter, c[r, 10] / u.diameter,
                        n_wd[0], n_wd[1], c[r, 13] / u.displacement])
        df = pd.DataFrame(out, columns=WALL_COLUMNS).sort_values(["wall", "i", "j"], ignore_index=True)
        return self._attrs(df, theta)

    def bodies(self, theta: float = 0.0) -> pd.DataFrame:
        """Disks in linmodel's site order: position ``x, y`` (2a), displacement ``ux, uy`` from
        the lattice site (m g / k_n), rotation ``rot`` (rad, counter-clockwise) and ``Phi``."""
        d = self._raw(theta)
        u = self.units
        # an engine that integrates displacements itself (LIGGGHTS) gives them drift-free
        disp = (d["tracked_pos"] if "tracked_pos" in d else d["pos"]) - d["refpos"]
        df = pd.DataFrame({
            "i": d["i"].astype(int), "j": d["j"].astype(int),
            "x": d["pos"][:, 0] / u.diameter, "y": d["pos"][:, 1] / u.diameter,
            "ux": disp[:, 0] / u.displacement, "uy": disp[:, 1] / u.displacement,
            "rot": d["rot"], "Phi": u.rotation_to_model(d["rot"]),
            "vx": d["vel"][:, 0], "vy": d["vel"][:, 1],
        })
        return self._attrs(df, theta)

    def history(self) -> pd.DataFrame:
        """theta, max_ratio (max |F_t|/(mu F_n)), n_sliding (disk contacts at the limit),
        n_sliding_xi (of them on xi contacts), n_near (within ``frames.NEAR_LIMIT`` of it, not at
        it), n_row_at_limit (contacts of the model's first slip's row at the limit),
        n_row_ever_at_limit (of that row, those at the limit at this or an earlier row),
        torque_row (wall torque about the pivot from the contact forces on the wall row, m g 2a,
        the model's ``sum_i i R_i``), torque_wall (the same from the wall's own contacts; noisy
        with stiff walls), unbalanced, kinetic, n_contacts, iteration, rate (rad per time
        unit, the last used), held (iterations the wall stood still since the previous row).
        Results written before a column existed lack it."""
        df = pd.read_csv(self.path / "history.csv")
        return self._attrs(df, float("nan"))

    def onset(self) -> float:
        """Onset theta: the first contact at the Coulomb limit (None: never), from the history."""
        h = self.history()
        return onset_from_ratio_history(h["theta"], h["max_ratio"])

    def robust_onset(self) -> float | None:
        """The theta at which ``robust_count`` contacts of the first slip's row have been at their
        Coulomb limit (``linmodel.coulomb.robust_count``; the model counts contacts that have
        slipped), between the two history rows around it: the k-th contact's arrival taken as
        evenly spread over that interval (None: never, or a result without the count). Results
        written before the ``n_row_ever_at_limit`` column count the contacts at the limit at each row."""
        h = self.history()
        k = self.meta.get("robust_count")
        col = next((c for c in ("n_row_ever_at_limit", "n_row_at_limit") if c in h), None)
        if k is None or col is None:
            return None
        n, th = h[col].to_numpy(float), h["theta"].to_numpy(float)
        hit = np.flatnonzero(n >= k)
        if not hit.size:
            return None
        i = int(hit[0])
        if i == 0 or n[i] == n[i - 1]:
            return float(th[i])
        return float(th[i - 1] + (k - n[i - 1] - 0.5) / (n[i] - n[i - 1]) * (th[i] - th[i - 1]))


def load(path) -> DemRun:
    """A finished result directory; ``fileformat.ResultError`` if it is incomplete or damaged."""
    path = Path(path)
    check_manifest(path, strict=False)  # a result may be read from a copy beside other files
    meta = json.loads((path / META).read_text())
    p = meta["params"]
    kw_scene = p["kw"] if p.get("kw_from_scene") else None
    scene = Scene(L=p["L"], mu=p["mu"], kt=p["kt"], alpha0=p["alpha0"], phig=p["phig"],
                  walls=p.get("walls", "sliding"), rotating=p["rotating"], kw=kw_scene)
    units = Units(diameter=p["diameter"], m=p["m"], g=p["g"], kn=p["kn"])
    return DemRun(path=path, meta=meta, scene=scene, units=units, kw=float(p["kw"]))
