"""Measures of a slip history, one function each, applied unchanged to the model and to DEM.

Every function takes plain arrays in the model's vocabulary (a ``linmodel.lattice.Lattice``,
per-contact slips ``dPsi = Psi - Psi0`` in units of ``m g / k_n``, forces ``N`` in ``m g``), so
neither side can be measured differently from the other.
"""
from __future__ import annotations

import numpy as np

from linmodel.lattice import contact_midpoints


def slip_scale(scene) -> float:
    """Tangential displacement at the Coulomb limit of the least loaded eta contact,
    ``mu g_eta / k_t``: the natural unit for deciding that a contact has slipped."""
    return scene.mu * scene.g_eta / scene.kt if scene.mu > 0 else 1.0


# a share of the slip at the Coulomb limit of the least loaded eta contact: above the DEM's
# reconstruction noise before any slip, and a value the slipped sets do not depend on
# (docs/dem_protocol.md)
SLIPPED_REL = 0.05
# zone orientation: eta contacts with at least this share of the window's largest increment,
# in 8-neighbour clusters of at least ZONE_MIN_SIZE contacts
ZONE_REL = 0.2
ZONE_MIN_SIZE = 4


def slipped_set(dPsi, scene, rel: float = SLIPPED_REL):
    """Contacts that carry plastic slip: ``|Psi - Psi0| > rel * mu g_eta / k_t``."""
    return np.abs(np.asarray(dPsi)) > rel * slip_scale(scene)


def jaccard(a, b):
    """``|a & b| / |a | b|`` of two boolean masks (1 when both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    u = (a | b).sum()
    return 1.0 if u == 0 else float((a & b).sum() / u)


def set_exceptions(lat, a, b):
    """Contacts in exactly one of the two sets, as ``[(i, j, dir, 'a'|'b'), ...]``."""
    ci, cj = lat.contact_ij()
    out = []
    for c in np.nonzero(np.asarray(a) ^ np.asarray(b))[0]:
        out.append((int(ci[c]), int(cj[c]), "eta" if lat.is_eta[c] else "xi", "a" if a[c] else "b"))
    return out


def slipped_slip(dPsi, scene) -> np.ndarray:
    """``|Psi - Psi0|`` on the slipped set, 0 elsewhere: what the slip measures sum.

    Not over every contact: a DEM's slip is rebuilt from positions and rotations, whose noise
    floor per contact, summed over ``L (L - 1)`` contacts, grows as ``L^2`` and would swamp the
    slip of the zones at large L; the slipped set's threshold lies well above that floor, and
    the same rule applies to both sides (docs/dem_protocol.md)."""
    d = np.abs(np.asarray(dPsi, float))
    return np.where(slipped_set(d, scene), d, 0.0)


def _counted_slip(dPsi, scene) -> np.ndarray:
    """``|Psi - Psi0|`` where the slip measures count it: the slipped set of ``scene``, or every
    contact when no scene is given."""
    return np.abs(np.asarray(dPsi, float)) if scene is None else slipped_slip(dPsi, scene)


def total_slip(dPsi, scene=None) -> float:
    """``sum |Psi - Psi0|`` over the slipped set of ``scene`` (``slipped_slip``: what the
    comparison uses), or over every contact when no scene is given."""
    return float(_counted_slip(dPsi, scene).sum())


def eta_share(lat, dPsi, scene=None) -> float:
    """Share of the total slip carried by eta contacts (1 when nothing slipped), over the
    slipped set of ``scene`` or over every contact when no scene is given."""
    d = _counted_slip(dPsi, scene)
    tot = d.sum()
    return 1.0 if tot == 0 else float(d[lat.is_eta].sum() / tot)


def zone_depth(lat, mask) -> int:
    """Deepest slipped contact below the free surface, ``max(L - 1 - i - j)`` (-1 if none)."""
    d = lat.depth()[np.asarray(mask, bool)]
    return int(d.max()) if d.size else -1


def _clusters(lat, members):
    """Connected clusters of eta contacts whose lower sites are lattice neighbours (8-way)."""
    ci, cj = lat.contact_ij()
    where = {(int(ci[c]), int(cj[c])): c for c in members}
    seen, clusters = set(), []
    for start in members:
        if start in seen:
            continue
        stack, comp = [start], []
        seen.add(start)
        while stack:
            c = stack.pop()
            comp.append(c)
            i, j = int(ci[c]), int(cj[c])
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    nb = where.get((i + di, j + dj))
                    if nb is not None and nb not in seen:
                        seen.add(nb)
                        stack.append(nb)
        clusters.append(np.array(comp))
    return clusters


def zone_orientation(lat, alpha0_rad, increment, rel: float = ZONE_REL, min_size: int = ZONE_MIN_SIZE):
    """Orientation of the active shear zones in one window of slip increments.

    Keep eta contacts whose increment ``|dPsi(theta) - dPsi(theta - 2)|`` is at least ``rel`` of
    the window's largest; connect those whose lower sites are lattice neighbours (diagonals
    included); for each cluster of at least ``min_size`` contacts take the increment-weighted
    principal axis of the contact midpoints in the real (oblique) geometry and its angle to the
    eta axis (0 to 90 degrees). Returns ``(clusters, weighted_mean_angle)``, clusters as dicts
    with ``size``, ``weight``, ``angle``, ``depth`` and ``population``: 'front' for a cluster
    closer in angle to the free surface than to eta (a front parallel to the surface, which
    advances as a whole), 'zone' otherwise (``zone_population``).
    """
    inc = np.abs(np.asarray(increment, float))
    eta = lat.is_eta
    top = inc[eta].max(initial=0.0)
    if top <= 0:
        return [], None
    members = np.nonzero(eta & (inc >= rel * top))[0]
    X = contact_midpoints(lat, alpha0_rad)
    e = np.array([np.cos(alpha0_rad), np.sin(alpha0_rad)])
    out = []
    for comp in _clusters(lat, members):
        if comp.size < min_size:
            continue
        w = inc[comp]
        x = X[comp]
        mean = (w[:, None] * x).sum(0) / w.sum()
        d = x - mean
        C = (w[:, None, None] * np.einsum("ka,kb->kab", d, d)).sum(0) / w.sum()
        ev, vec = np.linalg.eigh(C)
        axis = vec[:, -1]
        ang = float(np.degrees(np.arccos(min(1.0, abs(axis @ e)))))
        out.append(dict(size=int(comp.size), weight=float(w.sum()), angle=ang,
                        depth=int(lat.depth()[comp].max()),
                        population="front" if ang > 0.5 * surface_angle(alpha0_rad) else "zone"))
    if not out:
        return [], None
    W = np.array([c["weight"] for c in out])
    A = np.array([c["angle"] for c in out])
    return out, float((W * A).sum() / W.sum())


def surface_angle(alpha0_rad: float) -> float:
    """Angle in degrees (0 to 90) between the free surface ``i + j = const`` (direction
    ``xi - eta``) and the eta axis: 60 at alpha0 = 60."""
    e = np.array([np.cos(alpha0_rad), np.sin(alpha0_rad)])
    s = np.array([1.0, 0.0]) - e
    return float(np.degrees(np.arccos(min(1.0, abs(s @ e) / np.linalg.norm(s)))))


def zone_population(clusters) -> tuple:
    """``(weighted mean angle of the zones, share of the weight in surface-parallel fronts)`` of a
    window's clusters: the zone angle without the front, whose presence would otherwise flip the
    mean between two populations (None when no zone cluster is left)."""
    W = sum(c["weight"] for c in clusters)
    zones = [c for c in clusters if c.get("population", "zone") == "zone"]
    wz = sum(c["weight"] for c in zones)
    front = (W - wz) / W if W > 0 else 0.0
    if not zones or wz <= 0:
        return None, front
    return float(sum(c["weight"] * c["angle"] for c in zones) / wz), float(front)


def correlation_anisotropy(lat, increment):
    """Threshold-free orientation check: the normalized neighbour correlation of the eta-slip
    increment field along eta (j+1), xi (i+1) and the free surface (i+1, j-1).
    A zone elongated along eta gives the largest value along eta."""
    inc = np.abs(np.asarray(increment, float))
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    F = np.zeros((lat.L + 1, lat.L + 1))
    F[ci[e], cj[e]] = inc[e]
    norm = (F**2).sum()
    if norm == 0:
        return dict(eta=0.0, xi=0.0, surface=0.0)
    c_eta = (F[:, :-1] * F[:, 1:]).sum() / norm
    c_xi = (F[:-1, :] * F[1:, :]).sum() / norm
    c_sf = (F[:-1, 1:] * F[1:, :-1]).sum() / norm
    return dict(eta=float(c_eta), xi=float(c_xi), surface=float(c_sf))


def relative_l2(a, b) -> float:
    """``|a - b| / |b|`` (b is the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    nb = np.linalg.norm(b)
    return float(np.linalg.norm(a - b) / nb) if nb > 0 else float(np.linalg.norm(a))
