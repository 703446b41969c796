"""Report figures: slip and N maps side by side, histories, orientation per window."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from linmodel import io  # noqa: E402
from linmodel.figures import lattice_image  # noqa: E402

from . import measures as M  # noqa: E402


def _eta_image(lat, values):
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    return lattice_image(lat, values[e], (ci[e], cj[e]))


def _map_grid(sides, thetas, path, field, title, cmap, limits, size, suptitle=None, colorbar=False):
    """One lattice image per side (rows) and theta (columns), one colour range per column."""
    lat = sides[0].ops.lat
    fig, axes = plt.subplots(len(sides), len(thetas), figsize=(size[0] * len(thetas), size[1] * len(sides)),
                             squeeze=False)
    for c, th in enumerate(thetas):
        vmin, vmax = limits([field(s, th) for s in sides])
        for r, s in enumerate(sides):
            ax = axes[r, c]
            im = ax.imshow(_eta_image(lat, field(s, th)), origin="lower", cmap=cmap, vmin=vmin, vmax=vmax)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(title(th, vmin, vmax), fontsize=9)
            if c == 0:
                ax.set_ylabel(s.name, fontsize=8)
        if colorbar:
            fig.colorbar(im, ax=axes[:, c].tolist(), fraction=0.05)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    if not colorbar:
        fig.tight_layout()
    io.save_figure(fig, path, dpi=110)
    plt.close(fig)


def slip_maps(sides, thetas, path):
    """``|Psi_eta - Psi_eta^0|`` for every side (rows) at several theta (columns)."""
    have = lambda s: {round(x, 9) for x in s.thetas}  # noqa: E731
    thetas = [t for t in thetas if all(round(t, 9) in have(s) for s in sides)]
    _map_grid(sides, thetas, path, lambda s, th: np.abs(s.at(th)["dPsi"]),
              lambda th, lo, hi: rf"$\theta$ = {th:g} (max {hi:.3g})", "gray_r",
              lambda fs: (0, max(f.max() for f in fs) or 1.0), (2.6, 2.5),
              suptitle=r"slip $|\Psi_\eta - \Psi_\eta^0|$ (i right, j up, as the paper draws it)")


def n_maps(sides, thetas, path):
    """``N_eta`` for every side and theta, one shared colour range per theta."""
    lat = sides[0].ops.lat
    _map_grid(sides, thetas, path, lambda s, th: s.at(th)["N"],
              lambda th, lo, hi: rf"$N_\eta$, $\theta$ = {th:g}", "viridis",
              lambda fs: (min(f[lat.is_eta].min() for f in fs), 0), (3.0, 2.7), colorbar=True)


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
    io.save_figure(fig, path, dpi=110)
    plt.close(fig)


def orientation(per_side, path, names):
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, o in zip(names, per_side):
        th = sorted(o)
        ax.plot(th, [o[t]["mean"] if o[t]["mean"] is not None else np.nan for t in th], "o-", label=name)
        for t in th:
            for c in o[t]["clusters"]:
                ax.scatter([t], [c["angle"]], s=4 + c["size"], alpha=0.3, color="gray")
    ax.axhline(25, color="r", lw=0.8, ls="--", label="tolerance 25 deg")
    ax.set_xlabel(r"window end $\theta$ (window $(\theta - 2, \theta]$)")
    ax.set_ylabel("zone angle to the eta axis (deg)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    io.save_figure(fig, path, dpi=110)
    plt.close(fig)


def report_figures(folder, sides, results, snaps) -> dict:
    """The report's PNG files in the output folder (``linmodel.outdir``): name -> file name."""
    figs = {}
    out = folder.path
    for name in ("slip_maps.png", "N_maps.png", "histories.png", "orientation.png"):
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
