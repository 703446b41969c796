"""A run's outcome: the ``Result`` a simulation returns, its snapshots as files in an output
folder (``theta_5.0000/``), and a finished folder read back as a ``Result``."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import infra, paraview
from .equilibrium import initial_state
from .observables import contact_table, site_table
from .operators import build_operators, contact_angles
from .outdir import OutputFolder
from .record import RunOutcome, Snapshot
from .scene import Scene, SceneError


@dataclass(kw_only=True)
class Result(RunOutcome):
    """A run of the lattice model: ``RunOutcome`` with the operators and the initial slips."""

    ops: object
    Psi0: np.ndarray

    def snapshot(self, theta: float, stress: bool = True):
        """``(contacts, sites)`` DataFrames at the stored snapshot nearest ``theta``."""
        s = self.state(theta)
        return (contact_table(self.ops, s.N, s.T, s.Psi, self.Psi0, s.slipped),
                site_table(self.ops, s.q, s.N, s.T, s.theta, stress=stress))



def snapshot_name(theta: float) -> str:
    """``theta_5.0000``: four decimals, more where needed to keep distinct snapshots apart."""
    for d in range(4, 13):
        if abs(round(theta, d) - theta) <= 1e-12 * max(1.0, abs(theta)):
            return f"theta_{theta:.{d}f}"
    return f"theta_{theta:.12f}"


def write_snapshot(folder: OutputFolder, ops, s: Snapshot, Psi0, stress: bool, vtk: bool = False):
    contacts = contact_table(ops, s.N, s.T, s.Psi, Psi0, s.slipped)
    sites = site_table(ops, s.q, s.N, s.T, s.theta, stress=stress)
    with folder.folder(snapshot_name(s.theta)) as d:  # the snapshot appears whole or not at all
        infra.write_csv(d / "contacts.csv", contacts)
        infra.write_csv(d / "sites.csv", sites)
        infra.write_npz(d / "state.npz", theta=s.theta, q=s.q, N=s.N, T=s.T, Psi=s.Psi, Psi0=Psi0, slipped=s.slipped,
                     Psi_eq=s.Psi_eq)
        if vtk:
            paraview.write_snapshot(d, paraview.model_meshes(ops, s.q, s.N, s.T, s.Psi, Psi0, s.slipped))


def load_run(path) -> Result:
    """A finished run's folder (``simulate(out=...)`` or ``linmodel run``) as a ``Result``, its
    snapshots read from their ``state.npz``; SceneError if the folder holds no finished run."""

    path = Path(path)
    try:
        summary = json.loads((path / "summary.json").read_text())
        hist = pd.read_csv(path / "history.csv")
    except (OSError, ValueError) as e:
        raise SceneError(f"{path} holds no finished run ({e})") from None
    scene = Scene(**summary["scene"])
    # the turned contacts of a variant run, drawn again from its seed (the fields need its operators)
    ops = build_operators(scene, contact_angles(scene.L * (scene.L - 1), summary.get("direction_perturbation", 0.0),
                                                summary.get("seed", 0)))
    snaps, Psi0 = {}, None
    for theta in summary["snapshots"]:
        with np.load(path / snapshot_name(theta) / "state.npz") as z:
            Psi0 = z["Psi0"]
            snaps[float(theta)] = Snapshot(theta=float(z["theta"]), q=z["q"], N=z["N"], T=z["T"], Psi=z["Psi"],
                                           slipped=z["slipped"], Psi_eq=z["Psi_eq"] if "Psi_eq" in z else z["Psi"])
    if Psi0 is None:
        Psi0 = initial_state(ops).Psi0
    onset_exact = summary["onset_theta_exact"] if summary["onset_theta_exact"] is not None else math.inf
    return Result(scene=scene, ops=ops, Psi0=Psi0, onset_theta=summary["onset_theta"], onset_theta_exact=onset_exact,
                  summary=summary, history=hist, snapshots=snaps)
