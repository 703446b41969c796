"""Example 4: fields at a few wall angles for a fraction of the solves (the graded loop).

In the deterministic window the paper loop's error in dtheta is local in theta: only the steps
just before an output matter. ``method='graded'`` takes coarse steps and refines them
geometrically toward each snapshot. Here it is held against a fine uniform run and a uniform run
of about its cost.
"""
import sys

import numpy as np

from linmodel import Scene, simulate


def slip_eta(res, theta):
    s = res.state(theta)
    return (s.Psi - res.Psi0)[res.ops.lat.is_eta]


def main(L=30, theta=5.0):
    scene = Scene(L=L)
    ref = simulate(scene, theta_end=theta, dtheta=1.25e-4, snapshots=[theta])
    runs = {
        "graded (dtheta 0.1, grading 0.05)": simulate(scene, theta_end=theta, dtheta=0.1, method="graded",
                                                      grading=0.05, snapshots=[theta]),
        "uniform dtheta 0.016": simulate(scene, theta_end=theta, dtheta=0.016, method="direct", snapshots=[theta]),
        "uniform dtheta 0.004": simulate(scene, theta_end=theta, dtheta=0.004, method="direct", snapshots=[theta]),
    }
    f_ref = slip_eta(ref, theta)
    rows = []
    for name, r in runs.items():
        err = float(np.linalg.norm(slip_eta(r, theta) - f_ref) / np.linalg.norm(f_ref))
        rows.append((name, r.summary["solves"], err))
        print(f"{name:36s} {r.summary['solves']:6d} solves   slip field error at theta = {theta:g}: {err:.2e}")
    return rows


if __name__ == "__main__":
    main(L=int(sys.argv[1]) if len(sys.argv) > 1 else 30)  # e.g. `python examples/ex04_graded_loop.py 20`
