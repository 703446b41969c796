"""Report figures: slip and N maps side by side, histories, orientation per window."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Normalize, TwoSlopeNorm

from linmodel import infra  # noqa: E402
from linmodel.lattice import contact_midpoints  # noqa: E402

from . import measures as M  # noqa: E402
from .compare import TOL  # noqa: E402


def contact_map(ax, lat, alpha0_rad, values, mask, norm, cmap):
    """Values per contact drawn at the contact points in the real (oblique) geometry, as the V
    container has them; ``mask`` picks the contacts drawn."""
    xy = contact_midpoints(lat, alpha0_rad)[mask]
    ax.set_aspect("equal")
    ax.set_xlim(-0.8, lat.L + 0.3)
    ax.set_ylim(-0.8, (lat.L - 0.5) * np.sin(alpha0_rad) + 0.3)
    ax.figure.canvas.draw_idle()
    bbox = ax.get_window_extent().transformed(ax.figure.dpi_scale_trans.inverted())
    size = (0.92 * bbox.width * 72.0 / (lat.L + 1.1)) ** 2  # neighbouring markers just touch
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=np.asarray(values)[mask], s=size, marker="h", cmap=cmap, norm=norm,
                    linewidths=0)
    ax.plot([-0.5, lat.L], [-0.5, -0.5], color="0.3", lw=1.0)  # the walls, as in the paper's Fig. 1
    ax.plot([-0.5, -0.5 + (lat.L + 0.5) * np.cos(alpha0_rad)], [-0.5, -0.5 + (lat.L + 0.5) * np.sin(alpha0_rad)],
            color="0.3", lw=1.0)
    # the free surface i + j = L - 1, between the walls' ends
    ax.plot([lat.L, -0.5 + (lat.L + 0.5) * np.cos(alpha0_rad)], [-0.5, -0.5 + (lat.L + 0.5) * np.sin(alpha0_rad)],
            color="0.75", lw=0.6, ls=":")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)
    return sc


def _grid(sides, thetas, path, field, mask, label, cmap, symmetric, suptitle, difference=True):
    """Rows: the sides, then each DEM side minus the first (model) side; columns: theta. One
    colour scale per theta for the sides, one (diverging) per theta for the differences."""

    lat, a0 = sides[0].ops.lat, sides[0].scene.a0
    diffs = [s for s in sides[1:]] if difference else []
    nrow = len(sides) + len(diffs)
    fig, axes = plt.subplots(nrow, len(thetas), figsize=(3.3 * len(thetas) + 0.6, 2.6 * nrow), squeeze=False,
                             layout="constrained")
    for c, th in enumerate(thetas):
        vals = [field(s, th) for s in sides]
        lo = min(float(v[mask].min()) for v in vals)
        hi = max(float(v[mask].max()) for v in vals)
        if symmetric:
            norm = TwoSlopeNorm(0.0, min(lo, -1e-12), max(hi, 1e-12))
        else:  # a slip of 0 shows as light grey, so the whole packing stays visible
            norm = Normalize(lo - 0.04 * (hi - lo), hi if hi > lo else lo + 1)
        for r, (s, v) in enumerate(zip(sides, vals)):
            sc = contact_map(axes[r, c], lat, a0, v, mask, norm, cmap)
            if c == 0:
                axes[r, c].set_ylabel(s.name, fontsize=8)
        fig.colorbar(sc, ax=axes[: len(sides), c].tolist(), fraction=0.04, pad=0.02).set_label(label, fontsize=7)
        axes[0, c].set_title(rf"$\theta$ = {th:g}", fontsize=9)
        if diffs:
            dv = [field(s, th) - vals[0] for s in diffs]
            m = max(float(np.abs(d[mask]).max()) for d in dv) or 1.0
            dnorm = Normalize(-m, m)
            for k, (s, d) in enumerate(zip(diffs, dv)):
                sc = contact_map(axes[len(sides) + k, c], lat, a0, d, mask, dnorm, "RdBu_r")
                if c == 0:
                    axes[len(sides) + k, c].set_ylabel(f"{s.name}\nminus {sides[0].name}", fontsize=8)
            fig.colorbar(sc, ax=axes[len(sides):, c].tolist(), fraction=0.04, pad=0.02).set_label(
                "difference, " + label, fontsize=7)
    fig.suptitle(suptitle, fontsize=10)
    infra.save_figure(fig, path, dpi=120)
    plt.close(fig)


def slip_maps(sides, thetas, path):
    """``|Psi_eta - Psi_eta^0|`` on the eta contacts for every side at several theta, and each DEM
    side minus the model."""
    have = lambda s: {round(x, 9) for x in s.thetas}  # noqa: E731
    thetas = [t for t in thetas if all(round(t, 9) in have(s) for s in sides)]
    lat = sides[0].ops.lat
    _grid(sides, thetas, path, lambda s, th: np.abs(s.at(th)["dPsi"]), lat.is_eta,
          r"$|\Psi_\eta - \Psi_\eta^0|$ ($m g / k_n$)", "gray_r", False,
          "total slip on the eta contacts since theta = 0, in the V container's own geometry")


def n_maps(sides, thetas, path):
    """``N_eta`` for every side and theta without the wall column (i = 0, whose load from the
    frictionless wall is several times the interior's and would flatten the scale), and the
    differences."""
    lat = sides[0].ops.lat
    ci, _ = lat.contact_ij()
    _grid(sides, thetas, path, lambda s, th: s.at(th)["N"], lat.is_eta & (ci > 0),
          r"$N_\eta$ ($m g$; compression < 0)", "viridis", False,
          "normal force on the eta contacts (the column along the eta-wall left out)")


def histories(sides, path):
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for s in sides:
        h = s.history
        axes[0].plot(h["theta"], h["max_ratio"], label=s.name)
        axes[1].plot(h["theta"], h["wall_torque"], label=s.name)
        th = sorted(s.thetas)
        axes[2].plot(th, [M.total_slip(s.at(t)["dPsi"], s.scene) for t in th], "o-", label=s.name, ms=3)
    axes[0].set_ylabel(r"max $|F_t| / (\mu F_n)$")
    axes[1].set_ylabel(r"wall torque about the pivot ($m g\, 2a$)")
    axes[2].set_ylabel(r"total slip $\sum |\Psi - \Psi^0|$")
    for ax in axes:
        ax.set_xlabel(r"$\theta = 2a k_n (\alpha - \alpha_0) / m g$")
        ax.legend(fontsize=7)
    fig.tight_layout()
    infra.save_figure(fig, path, dpi=110)
    plt.close(fig)


def orientation(per_side, path, names):
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, o in zip(names, per_side):
        th = sorted(o)
        ax.plot(th, [o[t]["mean"] if o[t]["mean"] is not None else np.nan for t in th], "o-", label=name)
        for t in th:
            for c in o[t]["clusters"]:
                ax.scatter([t], [c["angle"]], s=4 + c["size"], alpha=0.3, color="gray")
    ax.axhline(TOL["orient_max"], color="r", lw=0.8, ls="--", label=f"tolerance {TOL['orient_max']:g} deg")
    ax.set_xlabel(rf"window end $\theta$ (window $(\theta - {TOL['orient_window']:g}, \theta]$)")
    ax.set_ylabel("zone angle to the eta axis (deg)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    infra.save_figure(fig, path, dpi=110)
    plt.close(fig)


REPORT_FIGURES = ("slip_maps.png", "N_maps.png", "histories.png", "orientation.png")


def report_figures(folder, sides, results, snaps) -> dict:
    """The report's PNG files in the output folder (``linmodel.outdir``): name -> file name."""
    figs = {}
    out = folder.path
    for name in REPORT_FIGURES:
        folder.record(name)
    sel = [t for t in (2, 4, 8, 12, 16, 20) if t in snaps] or snaps[-3:]
    slip_maps(sides, sel, out / "slip_maps.png")
    figs["slip maps"] = "slip_maps.png"
    n_maps(sides, [0.0, snaps[-1]], out / "N_maps.png")
    figs["N maps"] = "N_maps.png"
    histories(sides, out / "histories.png")
    figs["histories"] = "histories.png"
    # every side's zone angle, each from its comparison with the rigid-wall model (or the first pair)
    per_side, names = [], []
    for a, b, rows, det in results:
        for side, key in ((a, "a"), (b, "b")):
            if side.name not in names:
                names.append(side.name)
                per_side.append(det["orientation"][key])
    orientation(per_side, out / "orientation.png", names)
    figs["orientation"] = "orientation.png"
    return figs


def verdict_figure(summaries: dict, path):
    """Passed / asserted measures per pair and scene, from ``{scene label: summary.json dict}``:
    the one-glance answer to whether the model agrees with each engine."""
    labels = list(summaries)
    pairs = list(dict.fromkeys(f"{c['a']} vs {c['b']}" for s in summaries.values() for c in s["comparisons"]))
    fig, ax = plt.subplots(figsize=(1.6 + 1.9 * len(labels), 4.6),
                           layout="constrained")
    width = 0.8 / len(pairs)
    for k, pair in enumerate(pairs):
        xs, fr, txt = [], [], []
        for x, lab in enumerate(labels):
            c = next((c for c in summaries[lab]["comparisons"] if f"{c['a']} vs {c['b']}" == pair), None)
            if c is None:
                continue
            xs.append(x + (k - (len(pairs) - 1) / 2) * width)
            fr.append(c["passed"] / c["asserted"] if c["asserted"] else 0.0)
            txt.append(f"{c['passed']}/{c['asserted']}")
        bars = ax.bar(xs, fr, width * 0.92, label=pair)
        for b, t in zip(bars, txt):
            ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 0.01, t, ha="center", va="bottom", fontsize=6,
                    rotation=90)
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_ylim(0, 1.25)
    ax.set_ylabel("share of asserted measures within tolerance")
    ax.axhline(1.0, color="0.4", lw=0.6, ls=":")
    ax.legend(fontsize=6, loc="upper center", ncol=2, frameon=False)
    ax.set_title("model against DEM: every asserted measure, by scene and pair", fontsize=9)
    infra.save_figure(fig, path, dpi=150)
    plt.close(fig)
