"""The model's own irreproducibility on a scene: a round-off ensemble and the spread it gives
each late measure.

Once the shear zones compete the paper's loop amplifies round-off (README, "Caution"): a
``1e-12`` relative change of ``Psi^0`` moves total slip and torque late in the run by amounts
that no comparison can be held to. The ensemble is the reference model run again with
``Psi^0 (1 + perturbation xi_k)`` for seeds ``k = 1..members``; a measure's spread is the sample
standard deviation over the reference and the members. ``compare.compare_sides`` then asserts
those measures against ``max(tolerance, ENSEMBLE_SIGMAS x spread)`` and says so per row; where
the model is deterministic the spread is ~1e-10 and nothing changes.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path

import numpy as np

import linmodel
from linmodel import cache, infra

from . import measures as M
from .compare import TOL, orientation_windows
from .sides import model_side

PERTURBATION = 1e-12
SPREAD = "spread.json"


@dataclasses.dataclass
class Spread:
    """Ensemble standard deviations in the units of each row's score.

    total_slip   theta -> std of the total slip over the mean (the row's score is a relative difference)
    torque       (thetas, std of the wall torque over the mean) on the history grid
    zone_angle_mean  std of the mean zone angle over the orientation windows (degrees)
    members      ensemble size (the reference included)
    perturbation relative size of the Psi^0 perturbation
    """

    total_slip: dict
    torque: tuple
    zone_angle_mean: float | None
    members: int
    perturbation: float
    seconds: float = 0.0

    def torque_at(self, theta):
        th, sd = self.torque
        return np.interp(theta, th, sd)

    def to_dict(self) -> dict:
        th, sd = self.torque
        return dict(members=self.members, perturbation=self.perturbation, seconds=self.seconds,
                    total_slip={f"{t:g}": float(v) for t, v in self.total_slip.items()},
                    torque_max=float(np.max(sd)) if len(sd) else None,
                    torque_at={f"{t:g}": float(self.torque_at(t)) for t in (4.0, 8.0, 12.0, 16.0, 20.0)
                               if len(th) and th[0] <= t <= th[-1]},
                    zone_angle_mean=self.zone_angle_mean)


def run_members(scene, theta_end, dtheta, snaps, members, perturbation=PERTURBATION, progress=False):
    """The perturbed model runs (seeds 1..members) as comparison sides."""
    sides = []
    for k in range(1, members + 1):
        if progress:
            print(f"[compare] model ensemble member {k}/{members} (Psi0 x (1 + {perturbation:g} xi), seed {k})",
                  flush=True)
        res = linmodel.simulate(scene, theta_end=theta_end, dtheta=dtheta, snapshots=[0.0] + list(snaps),
                                psi0_perturbation=perturbation, seed=k)
        sides.append(model_side(res, f"model, seed {k}"))
    return sides


def spread_of(reference, members, perturbation=PERTURBATION, orient=None) -> Spread:
    """The spread of the late measures over ``[reference] + members`` (all model sides)."""

    sides = [reference] + list(members)
    total = {}
    for t in reference.thetas:
        if t <= 0:
            continue
        v = np.array([M.total_slip(s.at(t)["dPsi"], s.scene) for s in sides])
        total[float(t)] = float(v.std(ddof=1) / abs(v.mean())) if v.mean() != 0 else 0.0
    th = reference.history["theta"].to_numpy()
    tq = np.array([np.interp(th, s.history["theta"].to_numpy(), s.history["wall_torque"].to_numpy()) for s in sides])
    sd = tq.std(axis=0, ddof=1) / np.abs(tq.mean(axis=0))
    tol = orient or TOL
    ends = [t for t in reference.thetas if t >= tol["orient_from"]]
    means = []
    for s in sides:
        w = orientation_windows(s, ends, tol["orient_window"])
        xs = [v["mean"] for v in w.values() if v["mean"] is not None]
        if xs:
            means.append(float(np.mean(xs)))
    zone = float(np.std(means, ddof=1)) if len(means) > 1 else None
    return Spread(total_slip=total, torque=(th, sd), zone_angle_mean=zone, members=len(sides),
                  perturbation=perturbation)


def _key(scene, theta_end, dtheta, snaps, members, perturbation) -> str:

    # the model's code is part of the key: a changed loop is a new ensemble
    src = hashlib.sha256(b"".join(f.read_bytes() for f in sorted(Path(linmodel.__file__).parent.glob("*.py"))))
    blob = json.dumps(dict(scene=scene.to_dict(), theta_end=theta_end, dtheta=dtheta, snaps=list(snaps),
                           members=members, perturbation=perturbation, linmodel=src.hexdigest()),
                      sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def ensemble_spread(reference, theta_end, dtheta, snaps, members, cache_dir=None, perturbation=PERTURBATION,
                    progress=False) -> Spread:
    """The spread of ``reference`` (a model side) from ``members`` perturbed runs, kept in
    ``cache`` (a folder) under a key of everything it depends on: the model is deterministic, so
    a rerun of the same comparison reuses it."""


    label = "compare"
    if cache_dir is None:
        return _measure(reference, theta_end, dtheta, snaps, members, perturbation, progress)
    entry = Path(cache_dir).resolve() / (f"model-ensemble-L{reference.scene.L}-"
                                        f"{_key(reference.scene, theta_end, dtheta, snaps, members, perturbation)}")
    made = {}

    def make(work):
        made["spread"] = sp = _measure(reference, theta_end, dtheta, snaps, members, perturbation, progress)
        infra.write_json(work / SPREAD, dict(total_slip={f"{k!r}": v for k, v in sp.total_slip.items()},
                                             torque_theta=sp.torque[0].tolist(), torque_std=sp.torque[1].tolist(),
                                             zone_angle_mean=sp.zone_angle_mean, members=sp.members,
                                             perturbation=sp.perturbation, seconds=sp.seconds))

    entry, reused = cache.get(entry, make, label=label, quiet=not progress)
    if not reused:
        return made["spread"]
    d = json.loads((entry / SPREAD).read_text())
    return Spread(total_slip={float(k): v for k, v in d["total_slip"].items()},
                  torque=(np.array(d["torque_theta"]), np.array(d["torque_std"])),
                  zone_angle_mean=d["zone_angle_mean"], members=d["members"],
                  perturbation=d["perturbation"], seconds=d["seconds"])


def _measure(reference, theta_end, dtheta, snaps, members, perturbation, progress) -> Spread:
    t0 = time.perf_counter()
    sides = run_members(reference.scene, theta_end, dtheta, snaps, members, perturbation, progress)
    sp = spread_of(reference, sides, perturbation)
    sp.seconds = time.perf_counter() - t0
    return sp
