"""What the checkerboard at the corners of Fig. 3(b) is: the gear (alternating) rotation per
corner, measured against the choices that could make it.

For the paper scene (mu = 0.5) with sliding and with fixed walls: the smallest eigenvalues of
the reduced stiffness and how much of each mode is rotation (the soft gear band); the corner
contrast of the gear amplitude (``linmodel.gear.corner_contrast``: mean at a corner minus
mean in the bulk near the apex, which no choice of the null mode changes) in the no-slip
response ``q^1`` per unit theta, with the null mode pinned at the solver's site and at a bulk
site; and during the run, of ``Phi`` itself, of ``Phi - theta Phi^1`` (what the old figure
showed) and of the rotation the fitted uniform shear gives (``linmodel.gear.uniform_shear``).

    python benchmarks/bench_fig3b_corners.py --L 100 --out benchmarks/results/fig3b_corners.csv
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.bench_model import write_csv  # noqa: E402
from linmodel import gear, simulate  # noqa: E402
from linmodel.equilibrium import initial_state, linear_response  # noqa: E402
from linmodel.infra import limit_threads  # noqa: E402
from linmodel.observables import project_null_mode  # noqa: E402
from linmodel.operators import build_operators, loaded_sites  # noqa: E402
from linmodel.scene import Scene  # noqa: E402
from linmodel.solver import LinearSolver  # noqa: E402


def spectrum_rows(scene, k):
    ops = build_operators(scene)
    lat, n = ops.lat, ops.lat.n_sites
    vals, vecs = spla.eigsh(ops.K, k=k, sigma=-1e-9, which="LM")
    rows = []
    r = gear.regions(lat)
    for m in np.argsort(vals):
        q = ops.P @ vecs[:, m]
        w = q[:n] ** 2 + q[n : 2 * n] ** 2 + q[2 * n :] ** 2
        A = gear.gear_amplitude(ops, q[2 * n :])
        rows.append(dict(eigenvalue=vals[m], rotation_share=(q[2 * n :] ** 2).sum() / w.sum(),
                         gear_share=(A ** 2).sum() / max((q[2 * n :] ** 2).sum(), 1e-300),
                         corner_weight=(w[r["corner_xi"]].sum() + w[r["corner_eta"]].sum()) / w.sum()))
    return rows


def gear_sources(ops, q1):
    """Where the uniform shear of the no-slip state fails the torque balance: its tangential force
    ``T`` (median over the contacts) and the largest torque ``k_t B_T^T T`` it leaves on a wall
    particle and on any other particle."""
    lat, n = ops.lat, ops.lat.n_sites
    U, V, phi, _ = gear.uniform_shear(lat, ops.scene.a0, q1[:n], q1[n : 2 * n])
    T = ops.BT @ np.r_[U, V, np.full(n, phi)]
    torque = np.abs(ops.scene.kt * (ops.BT.T @ T)[2 * n :])
    wall = ((lat.i == 0) | (lat.j == 0)) & loaded_sites(lat, ops.loadable)
    return {"median T": float(np.median(T[ops.loadable])), "max torque on a wall particle": float(torque[wall].max()),
            "max torque elsewhere": float(torque[~wall].max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--dtheta", type=float, default=1e-4)
    ap.add_argument("--thetas", default="1,2,5,10,15,20")
    ap.add_argument("--modes", type=int, default=6, help="smallest eigenvalues of the stiffness per wall type")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    cmd = "python " + " ".join([Path(sys.argv[0]).as_posix() if sys.argv else "benchmarks/bench_fig3b_corners.py",
                                *(argv if argv is not None else sys.argv[1:])])
    thetas = [float(t) for t in a.thetas.split(",")]
    rows = []
    with limit_threads(1):
        for walls in ("sliding", "fixed"):
            scene = Scene(L=a.L, mu=a.mu, kt=0.1, alpha0=60.0, phig=-15.0, walls=walls)
            base = dict(L=a.L, mu=a.mu, walls=walls)
            for m, r in enumerate(spectrum_rows(scene, a.modes)):
                for key, val in r.items():
                    rows.append(dict(base, theta="", quantity=f"mode {m}: {key}", value=val))
            t0 = time.perf_counter()
            res = simulate(scene, theta_end=max(thetas), dtheta=a.dtheta, snapshots=thetas)
            seconds = time.perf_counter() - t0
            ops, lat = res.ops, res.ops.lat
            n = lat.n_sites
            q1 = linear_response(ops, LinearSolver(ops.K).solve)
            q0 = initial_state(ops).q0
            rows.append(dict(base, theta="", quantity="onset theta", value=res.onset_theta_exact))
            rows.append(dict(base, theta="", quantity="run seconds", value=seconds))
            # the null mode fixed another way: Phi pinned at a bulk site instead of the solver's
            P, K = gear.repinned(ops, int(lat.index[a.L // 4, a.L // 4 + 1]))
            q1b = P @ spla.splu(K).solve(-(P.T @ (gear.full_stiffness(ops) @ ops.w))) + ops.w
            for label, q in (("solver's pin", q1), ("pinned at (L/4, L/4 + 1)", q1b),
                             ("projected (output)", project_null_mode(ops, q1))):
                c = gear.corner_contrast(ops, q[2 * n :])
                for key in ("corner_xi", "corner_eta", "bulk_level", "bulk_smooth_rms"):
                    rows.append(dict(base, theta="", quantity=f"no-slip q1 per unit theta, {label}: {key}", value=c[key]))
            rows.append(dict(base, theta="", quantity="no-slip q1 per unit theta: uniform-shear rotation",
                             value=gear.uniform_shear(lat, scene.a0, q1[:n], q1[n : 2 * n])[2]))
            for key, val in gear_sources(ops, q1).items():
                rows.append(dict(base, theta="", quantity=f"uniform shear of q1, per unit theta: {key}", value=val))
            rows.append(dict(base, theta="", quantity="repinned q1: max translation change",
                             value=float(np.abs(q1b[: 2 * n] - q1[: 2 * n]).max())))
            for th in thetas:
                s = res.state(th)
                q = project_null_mode(ops, s.q)
                phi = q[2 * n :]
                fit = gear.uniform_shear(lat, scene.a0, q[:n] - q0[:n], q[n : 2 * n] - q0[n : 2 * n])[2]
                c = gear.corner_contrast(ops, phi)
                cs = gear.corner_contrast(ops, phi - s.theta * q1[2 * n :])
                shown = phi - fit
                out = dict(base, theta=s.theta)
                rows += [dict(out, quantity="Phi: corner_xi", value=c["corner_xi"]),
                         dict(out, quantity="Phi: corner_eta", value=c["corner_eta"]),
                         dict(out, quantity="Phi: bulk_smooth_rms", value=c["bulk_smooth_rms"]),
                         dict(out, quantity="Phi - theta Phi^1: corner_xi", value=cs["corner_xi"]),
                         dict(out, quantity="Phi - theta Phi^1: corner_eta", value=cs["corner_eta"]),
                         dict(out, quantity="uniform-shear rotation", value=fit),
                         dict(out, quantity="Phi - uniform shear: 98th percentile of |.|",
                              value=float(np.percentile(np.abs(shown), 98))),
                         dict(out, quantity="Phi - theta Phi^1: 98th percentile of |.|",
                              value=float(np.percentile(np.abs(phi - s.theta * project_null_mode(ops, q1)[2 * n :]), 98))),
                         dict(out, quantity="eta slip since theta = 0: sum |.|",
                              value=float(np.abs((s.Psi - res.Psi0)[lat.is_eta]).sum()))]
            print(f"{walls}: done in {seconds:.1f} s", flush=True)
    write_csv(a.out, rows, cmd)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
