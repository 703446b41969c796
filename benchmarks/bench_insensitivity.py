"""The paper's insensitivity claims (Sec. 3) against the model's own round-off chaos.

The paper: "The results of the numerical simulations were found to be insensitive to details
of the boundary conditions at the walls. In particular, they do not change qualitatively when
we used fixed boundary conditions", and "The results do not change qualitatively if either
alpha0 or phi_g is varied by several degrees". Each claim is one run here, set beside a
round-off ensemble of the paper's scene (``Psi0 * (1 + 1e-12 xi)``, seeds 1..5, and the
unperturbed run): a difference inside the ensemble's spread is chaos, not the parameter.

Runs, at L = 30 and L = 100 (k_t = 0.1, mu = 0.5, theta 0..20, the fast paper loop):
  paper          alpha0 = 60, phi_g = -15, sliding walls, dtheta = 1e-4 (the paper's step)
  ensemble k     the paper's scene, Psi0 perturbed at 1e-12, seed k
  walls=fixed    a wall particle's centre moves with the wall, its rotation free
  alpha0=57/63, phig=-12/-18
  dtheta=1e-3    the paper's scene with ten times coarser steps: is it inside the spread?

Measures at theta = 20 (comparisons.measures, on the contacts the equilibrium can load; the
contacts along a fixed wall carry nothing and are left out):
  onset          closed-form onset of slip, and the depth of its contact below the surface
  n_slipped      contacts with |Psi - Psi0| above 5% of the *paper's* mu g_eta / k_t (one
                 threshold for all runs, so that phi_g changes the physics, not the cut);
                 slip_depth: the deepest of them below the free surface
  zones          the shear zones active at theta = 20, as the comparison defines them
                 (measures.zone_orientation): eta contacts whose slip over theta 18..20 is at
                 least 0.2 of the largest, 8-connected clusters of at least 4; zone_depth: the
                 deepest contact of any of them, zone_angle: their weighted angle to eta. (The
                 total slip field is no good for counting: the slip along the free surface
                 joins every zone into one cluster.)
  total_slip, eta_share, wall_torque (normal reactions on the rotating wall about the pivot)

Output: ``<out>/insensitivity.csv`` (command in a comment header; one row per run, then per L
the ensemble's mean and std, and for every run ``z_<measure> = (x - mean) / std``) and
``<out>/insensitivity.png``.

    python benchmarks/bench_insensitivity.py --out benchmarks/results
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout: the package beside benchmarks/

from bench_model import write_csv  # noqa: E402

from comparisons.measures import eta_share, slipped_set, total_slip, zone_depth, zone_orientation  # noqa: E402
from linmodel import Scene, infra, simulate  # noqa: E402

PAPER = dict(mu=0.5, kt=0.1, alpha0=60.0, phig=-15.0)
MEASURES = ["onset", "n_slipped", "slip_depth", "zones", "zone_depth", "zone_angle", "total_slip", "eta_share",
            "wall_torque"]
VARIANTS = [("walls=fixed", dict(walls="fixed")), ("alpha0=57", dict(alpha0=57.0)), ("alpha0=63", dict(alpha0=63.0)),
            ("phig=-12", dict(phig=-12.0)), ("phig=-18", dict(phig=-18.0))]


def runs(L: int, n_ensemble: int, dtheta: float, coarse: float):
    """(label, kind, scene, dtheta, seed) of every run at one L."""
    paper = Scene(L=L, **PAPER)
    out = [("paper", "ensemble", paper, dtheta, 0)]
    out += [(f"ensemble {k}", "ensemble", paper, dtheta, k) for k in range(1, n_ensemble + 1)]
    out += [(name, "variant", Scene(L=L, **{**PAPER, **kw}), dtheta, 0) for name, kw in VARIANTS]
    out += [(f"dtheta={coarse:g}", "variant", paper, coarse, 0)]
    return out


def measure(scene: Scene, dtheta: float, seed: int, theta_end: float = 20.0, window: float = 2.0) -> dict:
    t = time.perf_counter()
    res = simulate(scene, theta_end=theta_end, dtheta=dtheta, snapshots=[theta_end - window, theta_end],
                   psi0_perturbation=1e-12 if seed else 0.0, seed=seed, stress=False)
    sec = time.perf_counter() - t
    lat, keep = res.ops.lat, res.ops.loadable
    s, s0 = res.state(theta_end), res.state(theta_end - window)
    dpsi = np.where(keep, s.Psi - res.Psi0, 0.0)
    sl = slipped_set(dpsi, Scene(L=scene.L, **PAPER)) & keep
    zs, angle = zone_orientation(lat, scene.a0, np.where(keep, s.Psi - s0.Psi, 0.0))
    oc = res.summary["onset_contact"]
    return dict(onset=res.onset_theta_exact, onset_depth=oc["depth"], onset_dir=oc["dir"],
                n_slipped=int(sl.sum()), slip_depth=zone_depth(lat, sl), zones=len(zs),
                zone_depth=max((z["depth"] for z in zs), default=-1),
                zone_angle=np.nan if angle is None else angle,
                zone_sizes=" ".join(str(z["size"]) for z in sorted(zs, key=lambda z: -z["depth"])),
                total_slip=total_slip(dpsi[keep]), eta_share=eta_share(lat, dpsi),
                wall_torque=float(res.history["wall_torque"].iloc[-1]),
                n_prescribed=int((~keep).sum()), seconds=sec, stepper=res.summary["stepper"],
                hist_theta=res.history["theta"].tolist(), hist_slip=res.history["total_slip"].tolist())


def table(rows: list) -> list:
    """Rows plus, per L, the ensemble's mean and std, and z-scores of every run against it."""
    out = []
    for L in sorted({r["L"] for r in rows}):
        rs = [r for r in rows if r["L"] == L]
        ens = [r for r in rs if r["kind"] == "ensemble"]
        mean = {m: float(np.mean([r[m] for r in ens])) for m in MEASURES}
        std = {m: float(np.std([r[m] for r in ens], ddof=1)) for m in MEASURES}
        for r in rs:
            for m in MEASURES:
                # the onset is closed-form: a 1e-12 change of Psi0 moves it by ~1e-12, so any
                # difference is real; std 0 means "deterministic", not "infinitely significant"
                r[f"z_{m}"] = (r[m] - mean[m]) / std[m] if std[m] > 1e-9 * max(1.0, abs(mean[m])) else np.nan
            out.append({k: v for k, v in r.items() if not k.startswith("hist_")})
        out.append(dict(L=L, run="ensemble mean", kind="summary", n_members=len(ens), **mean))
        out.append(dict(L=L, run="ensemble std", kind="summary", n_members=len(ens), **std))
    return out


def figure(rows: list, path: Path):
    """Per L: every run's measures relative to the ensemble mean, beside the ensemble's own
    +-3 std (grey), and the total slip against theta."""

    Ls = sorted({r["L"] for r in rows})
    show = ["onset", "n_slipped", "slip_depth", "zones", "zone_depth", "total_slip", "wall_torque"]
    fig, axes = plt.subplots(len(Ls), 2, figsize=(14, 4.6 * len(Ls)), squeeze=False,
                             gridspec_kw=dict(width_ratios=[2.3, 1]))
    for a, L in enumerate(Ls):
        rs = [r for r in rows if r["L"] == L]
        ens = [r for r in rs if r["kind"] == "ensemble"]
        var = [r for r in rs if r["kind"] == "variant"]
        ax = axes[a, 0]
        for b, m in enumerate(show):
            e = np.array([r[m] for r in ens], float)
            mean, sd = e.mean(), e.std(ddof=1)
            ax.bar(b, 2 * 300 * sd / abs(mean), bottom=-300 * sd / abs(mean), width=0.8, color="0.85", zorder=0)
            ax.plot(np.full(e.size, b - 0.36), 100 * (e / mean - 1), "k.", ms=4)
            for k, r in enumerate(var):
                ax.plot(b - 0.27 + 0.09 * k, 100 * (r[m] / mean - 1), "o", ms=6,
                        color=plt.cm.tab10(k), label=r["run"] if b == 0 else None)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xticks(range(len(show)))
        ax.set_xticklabels(show)
        ax.set_ylabel("relative to the ensemble mean (%)")
        ax.set_title(f"L = {L}, theta = 20: black dots the round-off ensemble ({len(ens)} runs), "
                     "grey its mean +- 3 std", fontsize=9)
        ax.legend(fontsize=7, ncol=3)
        ax = axes[a, 1]
        for r in ens:
            ax.plot(r["hist_theta"], r["hist_slip"], color="0.4", lw=0.8)
        for k, r in enumerate(var):
            ax.plot(r["hist_theta"], r["hist_slip"], color=plt.cm.tab10(k), lw=1.0, label=r["run"])
        ax.set_xlabel(r"$\theta$")
        ax.set_ylabel("total slip")
        ax.set_title(f"L = {L}: total slip (grey: ensemble)", fontsize=9)
    fig.suptitle("The paper's insensitivity claims (fixed walls, alpha0 and phi_g by 3 degrees) against "
                 "round-off chaos", fontsize=10)
    fig.tight_layout()
    infra.save_figure(fig, path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}", flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default=str(HERE / "results"))
    p.add_argument("--L", default="30,100", help="comma-separated sizes")
    p.add_argument("--dtheta", type=float, default=1e-4)
    p.add_argument("--coarse", type=float, default=1e-3, help="the coarser step checked against the spread")
    p.add_argument("--ensemble", type=int, default=5, help="perturbed members besides the unperturbed run")
    p.add_argument("--cache", default=None, help="folder keeping each run's measures (rerun only what is missing)")
    a = p.parse_args(argv)
    cache = Path(a.cache) if a.cache else None
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for L in [int(x) for x in a.L.split(",")]:
        for label, kind, scene, dt, seed in runs(L, a.ensemble, a.dtheta, a.coarse):
            key = f"{scene.key()}_{dt:g}_{seed}.json"
            if cache and (cache / key).exists():
                m = json.loads((cache / key).read_text())
            else:
                m = measure(scene, dt, seed)
                if cache:
                    (cache / key).write_text(json.dumps(m))
            print(f"L={L} {label}: onset {m['onset']:.4f}, slipped {m['n_slipped']}, zones {m['zones']}, "
                  f"total slip {m['total_slip']:.1f} ({m['seconds']:.1f} s)", flush=True)
            rows.append(dict(L=L, run=label, kind=kind, walls=scene.walls, alpha0=scene.alpha0, phig=scene.phig,
                             dtheta=dt, seed=seed, **m))
    out = Path(a.out)
    cmd = "python benchmarks/bench_insensitivity.py " + " ".join(argv if argv is not None else sys.argv[1:])
    write_csv(out / "insensitivity.csv", table(rows), cmd.strip())
    figure(rows, out / "insensitivity.png")


if __name__ == "__main__":
    main()
