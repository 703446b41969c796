"""What a run keeps while the wall turns: a history row at chosen angles, full snapshots at
others, and the running totals (onset, contacts that ever slipped, Coulomb check)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .coulomb import coulomb_ratio, coulomb_violation, robust_count
from .equilibrium import site_force_operator, wall_reactions, wall_torque


@dataclass
class Snapshot:
    theta: float
    q: np.ndarray
    N: np.ndarray
    T: np.ndarray
    Psi: np.ndarray  # after this step's slip update
    slipped: np.ndarray  # broken in this step
    Psi_eq: np.ndarray  # slips at which q is the equilibrium (before the update)


def nearest_snapshot(snapshots: dict, theta: float, dtheta: float, exact: bool = False):
    """The stored snapshot that ``theta`` maps to. On the uniform grid ``theta_k = k dtheta`` a
    snapshot sits at the step nearest its theta (within half a step), and an angle between the
    last step and theta_end maps to that last step; on a grid that lands on every snapshot
    (``exact``) only round-off is allowed. KeyError otherwise, naming what is stored."""
    if not snapshots:
        raise KeyError("this run stored no snapshots (pass snapshots=[...])")
    key = min(snapshots, key=lambda t: abs(t - theta))
    tol = 0.0 if exact else 0.5 * dtheta
    if not exact and key == max(snapshots) and key < theta < key + dtheta:
        tol = dtheta
    if abs(key - theta) > 1e-9 * max(1.0, abs(theta)) + tol:
        raise KeyError(f"no snapshot at theta = {theta}; stored: {sorted(snapshots)}")
    return snapshots[key]


@dataclass(kw_only=True)
class RunOutcome:
    """What every run of the wall keeps, full model or reduced: its scene, the onset of slip
    (stepped, and exact from the linear response), the summary, the history and the snapshots."""

    scene: object
    onset_theta: float | None
    onset_theta_exact: float
    summary: dict
    history: pd.DataFrame
    snapshots: dict = field(default_factory=dict)

    def state(self, theta: float):
        """The snapshot ``theta`` maps to (``nearest_snapshot``; a graded grid lands on each)."""
        exact = self.summary.get("method") == "graded"
        return nearest_snapshot(self.snapshots, theta, self.summary["dtheta"], exact=exact)


class Recorder:
    """Collects history rows and snapshots; ``on_snapshot(snapshot, history_rows)`` is called
    as soon as a snapshot is known (the output folder writes it there)."""

    def __init__(self, ops, Psi0, on_snapshot=None, progress=None, first_row=None):
        self.ops, self.Psi0 = ops, Psi0
        self.scene = ops.scene
        self.A = site_force_operator(ops)
        self.rows: list[dict] = []
        self.snapshots: dict = {}
        self.on_snapshot = on_snapshot
        self.progress = progress
        nc = ops.lat.n_contacts
        self.onset_theta = None
        self.onset_broken = None
        self.slipped_ever = np.zeros(nc, bool)
        self.last_broken = 0
        self.coulomb = 0.0
        self.steps = 0
        # the robust onset (linmodel.coulomb.robust_count): when that many of the first slip's row have slipped
        self.first_row = first_row
        self.robust_k = robust_count(first_row) if first_row is not None else None
        self.robust_onset = None

    def observe(self, theta, hist, snap, q, N, T, Psi, broken_idx, Psi_eq):
        """A history row and/or a snapshot of a complete state at ``theta``."""
        ops, sc = self.ops, self.scene
        if hist or snap:
            Rx, Re = wall_reactions(ops, N, T, q=q, theta=theta, A=self.A)
            dpsi = np.abs(Psi - self.Psi0)
            self.rows.append(dict(theta=theta, n_slipping=int(len(broken_idx)),
                                  n_slipped_total=int(self.slipped_ever.sum()),
                                  n_tension=int((N > 0).sum()), total_slip=float(dpsi.sum()),
                                  eta_slip=float(dpsi[ops.lat.is_eta].sum()),
                                  max_ratio=float(coulomb_ratio(N, T, sc.mu, sc.kt).max()),
                                  wall_torque=wall_torque(ops, Rx, Re)))
        if snap:
            slipped = np.zeros(ops.lat.n_contacts, bool)
            slipped[broken_idx] = True
            s = Snapshot(theta=theta, q=q.copy(), N=N.copy(), T=T.copy(), Psi=Psi.copy(), slipped=slipped,
                         Psi_eq=Psi_eq.copy())
            self.snapshots[theta] = s
            if self.on_snapshot is not None:
                self.on_snapshot(s, self.rows)

    def step(self, theta, info, hist, snap):
        """One step of the loop: ``info`` holds ``broken`` and, at exact steps, the whole state."""
        broken = info["broken"]
        self.steps += 1
        if len(broken):
            self.slipped_ever[broken] = True
            if self.onset_theta is None:
                self.onset_theta = theta
                self.onset_broken = np.asarray(broken).copy()
            if (self.robust_onset is None and self.first_row is not None
                    and int(self.slipped_ever[self.first_row].sum()) >= self.robust_k):
                self.robust_onset = theta
        self.last_broken = len(broken)
        if info["exact"]:
            sc = self.scene
            self.coulomb = max(self.coulomb, coulomb_violation(info["N"], info["T"], sc.mu, sc.kt))
            self.observe(theta, hist, snap, info["q"], info["N"], info["T"], info["Psi"], broken, info["Psi_eq"])
        if self.progress is not None:
            self.progress.update(theta, self.steps, len(broken))

    def history(self) -> pd.DataFrame:
        h = pd.DataFrame(self.rows)
        return h.drop_duplicates("theta", keep="last").sort_values("theta").reset_index(drop=True)
