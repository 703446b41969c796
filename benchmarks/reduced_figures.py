"""Figures of docs/reduced_model.md, drawn from the committed CSVs of bench_reduced.py only."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def _csv(path):
    return pd.read_csv(path, comment="#") if Path(path).exists() else None


def make_figures(results: Path, out: Path, cmd: str):
    out.mkdir(parents=True, exist_ok=True)
    made = []
    note = f"from {Path(results).name}/ by: {cmd}"

    z = _csv(results / "bench_reduced_zone.csv")
    if z is not None:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        b = z[z["what"] == "decay bins"]
        d = z[(z["what"] == "decay") & (z["L"] == 200) & (z["kt"] == 0.1) & (z["r_max"] == 10.0)].iloc[0]
        ax[0].loglog(b["r"], b["E_rms"], "o", label=f"full model, L = 200, k_t = 0.1 (slope {d['exponent']:.3f})")
        ax[0].loglog(b["r"], b["E_eq29"], "-", label=r"eq. (29): $K / 2\pi r'$")
        ax[0].set_xlabel(r"$r'$ from the tip")
        ax[0].set_ylabel(r"rms $|E'|$ on the annulus ($K = 1$)")
        ax[0].legend(fontsize=8)
        s = z[(z["what"] == "screening") & (z["L"] == 200) & (z["kt"] == 0.1)]
        mups = np.linspace(0.1, 4.5, 100)
        ax[1].plot(mups, np.degrees(np.arctan(mups)), "-", label=r"eq. (29): $\arctan \mu'$")
        ax[1].errorbar(s["mu_prime"], s["angle_max"], yerr=s["angle_bin"] / 2, fmt="o",
                       label="full model (15-degree bins)")
        ax[1].set_xlabel(r"$\mu'$")
        ax[1].set_ylabel(r"direction of largest $\nu \cdot E'$ (deg from $-\eta'$ to $-\xi$)")
        ax[1].legend(fontsize=8)
        fig.suptitle(note, fontsize=7)
        fig.tight_layout()
        p = out / "zone_field.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)

    st = _csv(results / "bench_reduced_stability.csv")
    if st is not None:
        fig, ax = plt.subplots(figsize=(6, 4))
        t = st[st["what"] == "threshold"]
        for mup, g in t.groupby("mu_prime"):
            bb = np.linspace(0.02, 0.98, 200) * mup
            line, = ax.plot(bb, (1 + mup * bb) / (bb * (mup - bb)), "-", lw=1)
            fin = np.isfinite(g["threshold"])
            ax.plot(g["beta"][fin], g["threshold"][fin], "o", color=line.get_color(), ms=4,
                    label=rf"$\mu'$ = {mup:g}: measured (eq. (27), FFT)")
            bc = g["beta_c"].iloc[0]
            ax.axvline(bc, color=line.get_color(), ls=":", lw=1)
        ax.set_yscale("log")
        ax.set_ylim(1, 200)
        ax.set_xlabel(r"slope $\beta$ of the perturbation")
        ax.set_ylabel(r"threshold of $\delta\psi / \langle\delta\psi\rangle$ (lines: eq. (33); dotted: $\beta_c$)")
        ax.legend(fontsize=7)
        ax.set_title(note, fontsize=6)
        fig.tight_layout()
        p = out / "stability_threshold.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)

    m = _csv(results / "bench_migration.csv")
    if m is not None and len(m):
        m = m[m["dtheta"] == 1e-3].sort_values("mu")
        fig, ax = plt.subplots(1, 3, figsize=(14, 4))
        ax[0].errorbar(m["mu"], m["beta_late"], yerr=m["beta_late_std"], fmt="o-", label="full model: tilt of growing zones")
        ax[0].plot(m["mu"], m["beta_c"], "s--", label=r"$\beta_c(\mu')$ (after eq. (33))")
        ax[0].set_xlabel(r"$\mu$ ($k_t$ = 0.1, L = 100)")
        ax[0].set_ylabel(r"$\beta = d\xi / d\eta'$")
        ax[0].legend(fontsize=8)
        ax[1].errorbar(m["mu"], m["drift_late"], yerr=m["drift_late_std"], fmt="o-", label="grown zones")
        ax[1].errorbar(m["mu"], m["drift_early"], yerr=m["drift_early_std"], fmt="s--", label="early drift of the pattern")
        ax[1].axhline(0, color="k", lw=0.5)
        ax[1].set_xlabel(r"$\mu$")
        ax[1].set_ylabel(r"migration per unit $\theta$ (columns)")
        ax[1].legend(fontsize=8)
        ax[2].errorbar(m["mu"], m["migration_per_length"], yerr=m["migration_per_length_std"], fmt="o-",
                       label=r"migration per unit zone length ($d\xi / d\ell$)")
        ax[2].errorbar(m["mu"], m["migration_distance"], yerr=m["migration_distance_std"], fmt="s--",
                       label=r"migration distance to $\theta$ = 20 (columns)")
        ax[2].axhline(0, color="k", lw=0.5)
        ax[2].set_xlabel(r"$\mu$")
        ax[2].legend(fontsize=8)
        fig.suptitle(note + "  (mean and std over round-off ensemble members)", fontsize=7)
        fig.tight_layout()
        p = out / "migration.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)

    o = _csv(results / "bench_reduced_onset.csv")
    lim = _csv(results / "bench_reduced_limit.csv")
    if o is not None:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for dep, g in o.groupby("depth"):
            line, = ax[0].semilogx(g["eps"], g["ratio_median"], "o-", label=f"full, depth {dep}")
            ax[0].semilogx(g["eps"], g["reduced_ratio_median"], "x:", color=line.get_color())
        ax[0].axhline(1, color="k", lw=0.5)
        ax[0].set_xlabel(r"$\epsilon = \sqrt{k_t}$ ($\mu'$ = 2.236, L = 30)")
        ax[0].set_ylabel(r"onset / $(-N'^0)$ (o full, x reduced solver)")
        ax[0].legend(fontsize=7)
        if lim is not None and "err_interior" in lim:
            L = lim[lim["err_interior"].notna()]
            for (fam, f), g in L.groupby(["family", "f"]):
                ax[1].loglog(g["eps"], g["err_interior"], "o-", label=f"{fam}, theta = {f:g} theta_1")
            ax[1].set_xlabel(r"$\epsilon = \sqrt{k_t}$")
            ax[1].set_ylabel(r"rel. L2 error of $\psi_\eta$, reduced vs full (interior)")
            ax[1].legend(fontsize=7)
        fig.suptitle(note, fontsize=7)
        fig.tight_layout()
        p = out / "limit.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)
    return made
