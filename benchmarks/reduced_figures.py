"""Figures of docs/reduced_model.md, drawn from the committed CSVs of bench_reduced.py only.

    python benchmarks/reduced_figures.py [--results benchmarks/results] [--out docs/reduced_model]

Each figure names the CSVs it is drawn from in a footer; the command that made a CSV is in its
header. Every figure is written through ``linmodel.infra.save_figure`` (checked for layout
defects before it is written).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout: the package beside benchmarks/

from linmodel import infra  # noqa: E402

DPI = 110


def _csv(path):
    return pd.read_csv(path, comment="#") if Path(path).exists() else None


def _footer(fig, *names):
    """The CSVs a figure is drawn from, in a strip below the constrained layout's axes."""
    strip = 0.16 / fig.get_figheight()  # inches: one line of 6-point text and a gap
    fig.get_layout_engine().set(rect=(0, strip, 1, 1 - strip))
    fig.text(0.005, 0.005, "data: benchmarks/results/" + ", ".join(names) + " (each with its command in its header)",
             fontsize=6, color="0.35", ha="left", va="bottom")


def _number_ticks(ax, values):
    """x ticks at ``values``, labelled as plain numbers: a log axis over less than a decade
    otherwise labels its minor ticks, on top of each other."""
    ax.xaxis.set_major_locator(FixedLocator(sorted(set(np.round(values, 6)))))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.2g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _save(fig, out, name, made):
    p = out / name
    infra.save_figure(fig, p, dpi=DPI)
    plt.close(fig)
    made.append(p)


def zone_figure(z, out, made):
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.3), layout="constrained")
    b = z[z["what"] == "decay bins"]
    d = z[(z["what"] == "decay") & (z["L"] == 200) & (z["kt"] == 0.1) & (z["r_max"] == 10.0)].iloc[0]
    ax[0].loglog(b["r"], b["E_rms"], "o", label=f"full model, L = 200, $k_t$ = 0.1 (slope {d['exponent']:.3f})")
    ax[0].loglog(b["r"], b["E_eq29"], "-", label=r"eq. (29): $K / 2\pi r'$")
    _number_ticks(ax[0], [2, 3, 4, 6, 8])
    ax[0].set_xlabel(r"$r'$ from the tip")
    ax[0].set_ylabel(r"rms $|E'|$ on the annulus ($K = 1$)")
    ax[0].set_title("(a) decay of the field of a slip line", fontsize=9)
    ax[0].legend(fontsize=8)
    s = z[(z["what"] == "screening") & (z["L"] == 200) & (z["kt"] == 0.1)]
    mups = np.linspace(0.1, 4.5, 100)
    ax[1].plot(mups, np.degrees(np.arctan(mups)), "-", label=r"eq. (29): $\arctan \mu'$")
    ax[1].errorbar(s["mu_prime"], s["angle_max"], yerr=s["angle_bin"] / 2, fmt="o",
                   label="full model, L = 200 (bar: its 15-degree bin)")
    ax[1].set_xlabel(r"$\mu'$")
    ax[1].set_ylabel(r"direction (deg from $-\eta'$ toward $-\xi$)")
    ax[1].set_title(r"(b) direction of the largest $\nu \cdot E'$", fontsize=9)
    ax[1].legend(fontsize=8, loc="lower right")
    _footer(fig, "bench_reduced_zone.csv")
    _save(fig, out, "zone_field.png", made)


def stability_figure(st, out, made):
    fig, ax = plt.subplots(figsize=(6.6, 4.6), layout="constrained")
    t = st[st["what"] == "threshold"]
    for mup, g in t.groupby("mu_prime"):
        bb = np.linspace(0.02, 0.98, 200) * mup
        line, = ax.plot(bb, (1 + mup * bb) / (bb * (mup - bb)), "-", lw=1)
        fin = np.isfinite(g["threshold"])
        ax.plot(g["beta"][fin], g["threshold"][fin], "o", color=line.get_color(), ms=4,
                label=rf"$\mu'$ = {mup:g}")
        ax.axvline(g["beta_c"].iloc[0], color=line.get_color(), ls=":", lw=1)
    ax.plot([], [], "k-", lw=1, label="eq. (33)")
    ax.plot([], [], "ko", ms=4, label="measured (eq. (27), FFT)")
    ax.plot([], [], "k:", lw=1, label=r"$\beta_c(\mu')$")
    ax.set_yscale("log")
    ax.set_ylim(1, 200)
    ax.set_xlabel(r"slope $\beta$ of the perturbation")
    ax.set_ylabel(r"threshold of $\delta\psi / \langle\delta\psi\rangle$")
    ax.set_title("the critical state: threshold of a perturbation (eqs. (31)-(34))", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    _footer(fig, "bench_reduced_stability.csv")
    _save(fig, out, "stability_threshold.png", made)


def full_stability_figure(fs, out, made):
    """bench_reduced_fullstability.csv: the full loop's growth factor per iteration against beta at
    one peak/mean ratio, with eq. (33)'s range of growth at that ratio marked; and the full
    model's threshold against eq. (33)'s."""
    from linmodel.reduced import band_gain, stability_threshold, unstable_range

    allscan = fs[fs["what"] == "beta scan"]
    kts = sorted(allscan["kt"].unique(), reverse=True)
    scan = allscan[allscan["kt"] == kts[0]]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    for mup, g in scan.groupby("mu_prime"):
        g = g.sort_values("beta")
        small = allscan[(allscan["mu_prime"] == mup) & (allscan["kt"] == kts[-1])].sort_values("beta")
        R = float(g["ratio"].iloc[0])
        bb = np.linspace(0.005, 1.2, 400) * mup
        lo_hi = unstable_range(R, mup)
        pred = np.where(stability_threshold(bb, mup) < R, (1 + band_gain(bb, mup)) / 2, 1.0)
        pred = np.where((bb > 0) & (bb < mup), pred, 1.0)
        line, = ax[0].plot(bb, pred, "-", lw=1)
        c = line.get_color()
        ax[0].plot(g["beta"], g["rate"], "o", color=c, ms=4,
                   label=rf"$\mu'$ = {mup:g}, peak/mean {R:.2f} (= 1.5 / $\beta_c^2$)")
        if lo_hi is not None:
            for edge in lo_hi:
                ax[0].axvline(edge, color=c, ls="--", lw=0.8)
        ax[0].axvline(g["beta_c"].iloc[0], color=c, ls=":", lw=1)
        ax[1].plot(bb[bb < 0.98 * mup], stability_threshold(bb[bb < 0.98 * mup], mup), "-", color=c, lw=1)
        fin = np.isfinite(g["threshold_full"])
        ax[1].plot(g["beta"][fin], g["threshold_full"][fin], "o", color=c, ms=4, label=rf"$\mu'$ = {mup:g}")
        if len(small) and kts[-1] != kts[0]:
            ax[0].plot(small["beta"], small["rate"], "o", color=c, ms=6, mfc="none", mew=0.8)
            fs_ = np.isfinite(small["threshold_full"])
            ax[1].plot(small["beta"][fs_], small["threshold_full"][fs_], "o", color=c, ms=6, mfc="none", mew=0.8)
        ax[1].plot(g["beta"], g["threshold_eq27_fft"], "x", color=c, ms=5)
        ax[1].axvline(g["beta_c"].iloc[0], color=c, ls=":", lw=1)
    ax[0].plot([], [], "k-", lw=1, label=r"$(1 + G)/2$ where eq. (33) says it grows, else 1")
    ax[0].plot([], [], "k--", lw=0.8, label="eq. (33): edges of the growing range")
    ax[0].plot([], [], "k:", lw=1, label=r"$\beta_c$ (eq. (34))")
    if kts[-1] != kts[0]:
        for a in ax:
            a.plot([], [], "ko", ms=6, mfc="none", mew=0.8, label=f"full model at $k_t$ = {kts[-1]:g}")
    ax[0].set_xlabel(rf"slope $\beta$ of the band (filled: $k_t$ = {kts[0]:g}; width 2 columns)")
    ax[0].set_ylabel("growth factor of the peak per iteration")
    ax[0].set_title("(a) the full model's loop at fixed theta from its critical state", fontsize=9)
    ax[0].legend(fontsize=7, loc="upper right")
    ax[0].set_ylim(0.97, 1.6)  # room above the points for the legend
    ax[1].plot([], [], "k-", lw=1, label="eq. (33)")
    ax[1].plot([], [], "ko", ms=4, label=f"full model (torus), $k_t$ = {kts[0]:g}")
    ax[1].plot([], [], "kx", ms=5, label="eq. (27) by FFT, same band")
    ax[1].set_yscale("log")
    ax[1].set_ylim(0.9, 60)  # room below eq. (34)'s minimum for the legend
    ax[1].yaxis.set_major_locator(FixedLocator([1, 2, 3, 5, 10, 20, 50]))
    ax[1].yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
    ax[1].yaxis.set_minor_locator(NullLocator())
    ax[1].set_xlabel(r"slope $\beta$ of the band")
    ax[1].set_ylabel(r"threshold of $\delta\psi / \langle\delta\psi\rangle$")
    ax[1].set_title("(b) threshold: full model against eq. (33)", fontsize=9)
    ax[1].legend(fontsize=7, ncol=3, loc="lower center")
    _footer(fig, "bench_reduced_fullstability.csv")
    _save(fig, out, "full_stability.png", made)


def migration_figure(m, out, made):
    m = m[m["dtheta"] == 1e-3].sort_values("mu")
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.6), layout="constrained")
    ax = ax.ravel()
    ax[0].errorbar(m["mu"], m["beta_late"], yerr=m["beta_late_std"], fmt="o-", label="full model: tilt of growing zones")
    ax[0].plot(m["mu"], m["beta_c"], "s--", label=r"$\beta_c(\mu')$ (after eq. (33))")
    ax[0].set_ylabel(r"$\beta = d\xi / d\eta'$")
    ax[0].set_title("(a) tilt of the growing zones", fontsize=9)
    ax[1].errorbar(m["mu"], m["drift_late"], yerr=m["drift_late_std"], fmt="o-", label="grown zones")
    ax[1].errorbar(m["mu"], m["drift_early"], yerr=m["drift_early_std"], fmt="s--", label="early drift of the pattern")
    ax[1].set_ylabel(r"drift per unit $\theta$ (columns)")
    ax[1].set_title(r"(b) drift along $\xi$ per unit $\theta$", fontsize=9)
    ax[2].errorbar(m["mu"], m["migration_distance"], yerr=m["migration_distance_std"], fmt="o-",
                   label="grown zones")
    ax[2].set_ylabel("migration distance (columns)")
    ax[2].set_title(r"(c) migration of grown zones up to $\theta$ = 20", fontsize=9)
    ax[3].errorbar(m["mu"], m["migration_per_length"], yerr=m["migration_per_length_std"], fmt="o-",
                   label="grown zones")
    ax[3].set_ylabel(r"$d\xi / d\ell$ (columns per column of zone length)")
    ax[3].set_title("(d) migration per unit zone length", fontsize=9)
    for a in ax:
        a.set_xlabel(r"$\mu$ ($k_t$ = 0.1, L = 100; mean and std over round-off members)", fontsize=8)
        a.legend(fontsize=8)
        if a is not ax[0]:
            a.axhline(0, color="k", lw=0.5)
    _footer(fig, "bench_migration.csv")
    _save(fig, out, "migration.png", made)


def limit_figure(o, lim, out, made):
    fig, ax = plt.subplots(1, 2, figsize=(10.5, 4.5), layout="constrained")
    for dep, g in o.groupby("depth"):
        line, = ax[0].semilogx(g["eps"], g["ratio_median"], "o-", label=f"full, depth {dep} ({g['n'].iloc[0]} contacts)")
        ax[0].semilogx(g["eps"], g["reduced_ratio_median"], "x:", color=line.get_color())
    ax[0].plot([], [], "kx:", label="reduced solver (same colours)")
    deep = o[o["depth"] == o["depth"].max()].sort_values("eps").iloc[-1]
    if deep["ratio_median"] > 1:  # the deepest row's few interior contacts sit next to the eta-wall
        ax[0].annotate(f"depth {deep['depth']}: its {deep['n']} interior contacts\nare next to the eta-wall (see text)",
                       xy=(deep["eps"], deep["ratio_median"]), xytext=(0.04, 1.035), fontsize=7,
                       arrowprops=dict(arrowstyle="->", lw=0.6))
    ax[0].axhline(1, color="k", lw=0.5)
    _number_ticks(ax[0], o["eps"])
    ax[0].set_xlabel(r"$\epsilon = \sqrt{k_t}$ ($\mu'$ = 2.236, L = 30)")
    ax[0].set_ylabel(r"onset / $(-N'^0)$, median over interior contacts")
    ax[0].set_title(r"(a) onset per depth against $-N'^0$", fontsize=9)
    ax[0].legend(fontsize=7)
    names = ["bench_reduced_onset.csv"]
    if lim is not None and "err_interior" in lim:
        L = lim[lim["err_interior"].notna()]
        for (fam, f), g in L.groupby(["family", "f"]):
            fam_tex = r"L $\propto 1/\sqrt{k_t}$" if fam.startswith("L ~") else "L = 30"
            ax[1].loglog(g["eps"], g["err_interior"], "o-", label=rf"{fam_tex}, $\theta$ = {f:g} $\theta_1$")
        _number_ticks(ax[1], L["eps"])
        ax[1].set_xlabel(r"$\epsilon = \sqrt{k_t}$ ($\mu'$ = 2.236)")
        ax[1].set_ylabel(r"rel. L2 error of $\psi_\eta$ (interior)")
        ax[1].set_title("(b) slip field: reduced loop against the full loop", fontsize=9)
        ax[1].legend(fontsize=7)
        names.append("bench_reduced_limit.csv")
    _footer(fig, *names)
    _save(fig, out, "limit.png", made)


def make_figures(results: Path, out: Path) -> list:
    """The PNGs of docs/reduced_model.md from the CSVs in ``results`` that exist; their paths."""
    results, out = Path(results), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    made = []
    z = _csv(results / "bench_reduced_zone.csv")
    if z is not None:
        zone_figure(z, out, made)
    st = _csv(results / "bench_reduced_stability.csv")
    if st is not None:
        stability_figure(st, out, made)
    fs = _csv(results / "bench_reduced_fullstability.csv")
    if fs is not None:
        full_stability_figure(fs, out, made)
    m = _csv(results / "bench_migration.csv")
    if m is not None and len(m):
        migration_figure(m, out, made)
    o = _csv(results / "bench_reduced_onset.csv")
    if o is not None:
        limit_figure(o, _csv(results / "bench_reduced_limit.csv"), out, made)
    return made


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument("--out", default=str(HERE.parent / "docs" / "reduced_model"))
    a = ap.parse_args(argv)
    for p in make_figures(Path(a.results), Path(a.out)):
        print(p)


if __name__ == "__main__":
    main()
