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

ONSET_ZOOM = 2.5  # the onset panel of the histories spans this many times the latest onset
DPI = 120  # the contact maps: a marker per contact needs the pixels at L = 100


def contact_map(ax, lat, alpha0_rad, values, mask, norm, cmap):
    """Values per contact drawn at the contact points in the real (oblique) geometry, as the V
    container has them; ``mask`` picks the contacts drawn. The markers are sized by
    ``fit_markers`` once the figure's layout is final."""
    xy = contact_midpoints(lat, alpha0_rad)[mask]
    ax.set_aspect("equal")
    ax.set_xlim(-0.8, lat.L + 0.3)
    ax.set_ylim(-0.8, (lat.L - 0.5) * np.sin(alpha0_rad) + 0.3)
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=np.asarray(values)[mask], s=1.0, marker="h", cmap=cmap, norm=norm,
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


def fit_markers(fig, maps):
    """Each ``(axes, scatter, L)`` of ``contact_map`` given markers that just touch their
    neighbours, from the axes' width after one run of the layout (not one draw per map)."""
    fig.get_layout_engine().execute(fig)
    for ax, sc, L in maps:
        ax.apply_aspect()
        bbox = ax.get_position(original=False).transformed(fig.transFigure).transformed(fig.dpi_scale_trans.inverted())
        sc.set_sizes([(0.92 * bbox.width * 72.0 / (L + 1.1)) ** 2])


def _grid(sides, thetas, path, field, mask, label, cmap, symmetric, suptitle, difference=True):
    """Rows: the sides, then each DEM side minus the first (model) side; columns: theta. One
    colour scale per theta for the sides, one (diverging) per theta for the differences."""

    lat, a0 = sides[0].ops.lat, sides[0].scene.a0
    diffs = [s for s in sides[1:]] if difference else []
    nrow = len(sides) + len(diffs)
    fig, axes = plt.subplots(nrow, len(thetas), figsize=(3.3 * len(thetas) + 0.6, 2.6 * nrow), squeeze=False,
                             layout="constrained")
    maps = []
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
            maps.append((axes[r, c], sc, lat.L))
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
                maps.append((axes[len(sides) + k, c], sc, lat.L))
                if c == 0:
                    axes[len(sides) + k, c].set_ylabel(f"{s.name}\nminus {sides[0].name}", fontsize=8)
            fig.colorbar(sc, ax=axes[len(sides):, c].tolist(), fraction=0.04, pad=0.02).set_label(
                "difference, " + label, fontsize=7)
    fig.suptitle(suptitle, fontsize=10)
    # a right margin of its own: with the maps' fixed aspect, constrained layout let the last
    # colorbar's label (beside tick labels such as -0.75) leave the canvas by 6 px at L = 10
    fig.get_layout_engine().set(rect=(0, 0, 0.99, 1))
    fit_markers(fig, maps)
    infra.save_figure(fig, path, dpi=DPI)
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
    """Coulomb ratio, wall torque and total slip against theta for every side, and the ratio again
    over the first few onsets in theta: at low mu the onset takes a few percent of the run."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.6), layout="constrained")
    (whole, zoom), (torque, slip) = axes
    onsets = [s.onset for s in sides if s.onset is not None and np.isfinite(s.onset)]
    end = max(float(s.history["theta"].max()) for s in sides)
    near = min(end, ONSET_ZOOM * max(onsets)) if onsets else end
    for s in sides:
        h = s.history
        line, = whole.plot(h["theta"], h["max_ratio"], label=s.name)
        part = h[h["theta"] <= near * 1.001]
        zoom.plot(part["theta"], part["max_ratio"], color=line.get_color(), label=s.name)
        if s.onset is not None and np.isfinite(s.onset):
            zoom.axvline(s.onset, color=line.get_color(), ls=":", lw=0.8)
        torque.plot(h["theta"], h["wall_torque"], label=s.name)
        th = sorted(s.thetas)
        slip.plot(th, [M.total_slip(s.at(t)["dPsi"], s.scene) for t in th], "o-", label=s.name, ms=3)
    zoom.set_xlim(0, near)
    zoom.plot([], [], "k:", lw=0.8, label="onset of slip")
    whole.set_title("(a) the largest Coulomb ratio, whole run", fontsize=9)
    zoom.set_title(rf"(b) the same around the onset, $\theta \leq$ {near:.3g}", fontsize=9)
    torque.set_title("(c) torque of the normal reactions on the rotating wall", fontsize=9)
    slip.set_title(r"(d) total slip since $\theta$ = 0 (snapshots)", fontsize=9)
    for ax in (whole, zoom):
        ax.set_ylabel(r"max $|F_t| / (\mu F_n)$")
    torque.set_ylabel(r"wall torque about the pivot ($m g\, 2a$)")
    slip.set_ylabel(r"total slip $\sum |\Psi - \Psi^0|$ ($m g / k_n$)")
    for ax in axes.ravel():
        ax.set_xlabel(r"$\theta = 2a k_n (\alpha - \alpha_0) / m g$")
        ax.legend(fontsize=7)
    infra.save_figure(fig, path, dpi=110)
    plt.close(fig)


def orientation(per_side, path, names):
    """Each side's mean zone angle per window, its zone clusters, and the thresholds the
    comparison uses: the paper's claim on each side, the agreement between sides."""
    fig, ax = plt.subplots(figsize=(9, 4.4), layout="constrained")
    for name, o in zip(names, per_side):
        th = sorted(o)
        ax.plot(th, [o[t]["mean"] if o[t]["mean"] is not None else np.nan for t in th], "o-", label=name, zorder=3)
    pts = [(t, c["angle"], 4 + c["size"]) for o in per_side for t in o for c in o[t]["clusters"]]
    if pts:
        t, a, size = zip(*pts)
        ax.scatter(t, a, s=size, alpha=0.3, color="gray", zorder=2,
                   label="a zone cluster of any side\n(marker area: its contacts)")
    ax.axhline(TOL["orient_max"], color="r", lw=0.8, ls="--",
               label=f"cut-off of the paper's claim: each side's\nmean below {TOL['orient_max']:g} deg in every window")
    ax.set_xlabel(rf"window end $\theta$ (window $(\theta - {TOL['orient_window']:g}, \theta]$)")
    ax.set_ylabel("zone angle to the eta axis (deg)")
    ax.set_title(rf"sides agree when their mean angles over the windows ending at $\theta \geq$ "
                 rf"{TOL['orient_from']:g} differ by at most {TOL['orient_mean_diff']:g} deg", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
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
    """Every comparison's verdict at one glance, from ``{scene label: summary.json dict}``: one
    row per scene, one column per pair, each cell coloured by its worst outcome (a failing
    measure, else one not determined, else all pass) and labelled pass / fail / not determined of
    asserted (fixed tolerances: no third count). A grid, not bars: a sweep adds rows, and row
    labels do not collide however many there are."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    labels = list(summaries)
    pairs = list(dict.fromkeys(f"{c['a']} vs {c['b']}" for s in summaries.values() for c in s["comparisons"]))
    outcome = np.full((len(labels), len(pairs)), np.nan)  # 0 all pass, 1 some not determined, 2 some fail
    fig, ax = plt.subplots(figsize=(max(7.0, 2.6 + 1.55 * len(pairs)), 1.5 + 0.34 * len(labels)), layout="constrained")
    for y, lab in enumerate(labels):
        for c in summaries[lab]["comparisons"]:
            x = pairs.index(f"{c['a']} vs {c['b']}")
            n, p = c["asserted"], c["passed"]
            f, u = c.get("failed", n - p), c.get("undetermined")
            outcome[y, x] = 2 if f else (1 if u else 0)
            txt = f"{p} / {f} / {u} of {n}" if u is not None else f"{p} / {f} of {n}"
            ax.text(x, y, txt, ha="center", va="center", fontsize=6.5)
    colours = ["#7fc97f", "#fdc086", "#f0027f"]
    ax.imshow(outcome, cmap=ListedColormap(colours), vmin=-0.5, vmax=2.5, aspect="auto")
    ax.set_xticks(range(len(pairs)), [p.replace(" vs ", "\nvs ") for p in pairs], fontsize=6.5)
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.tick_params(axis="x", top=True, labeltop=True, bottom=False, labelbottom=False)
    ax.legend(handles=[Patch(color=c, label=t) for c, t in
                       zip(colours, ("every asserted measure passes", "none fails, some not determined",
                                     "some fail"))],
              fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=3, frameon=False)
    ax.set_title("model against DEM, every committed comparison:\npass / fail / not determined of asserted "
                 "(V&V 20), or pass / fail (fixed tolerances)", fontsize=7.5)
    infra.save_figure(fig, path, dpi=150)
    plt.close(fig)


def trend_figures(path_of, df, swept, conditions: str) -> dict:
    """Per swept parameter: the onset and the total slip at theta_end of the model and of each
    engine, and the share of asserted measures that pass, against each parameter in ``swept``
    (the tidy table ``df`` of ``comparisons.sweep``); the title gives ``conditions``, what every
    row shares (L among it). ``path_of(name)`` is where a file goes (an output folder's
    ``record``). Name -> file name."""
    figs = {}
    ok = df[df["error"].isna()] if "error" in df else df
    if ok.empty:
        return figs
    for p in swept:
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), layout="constrained")
        model = ok[ok["tolerance"] == "model"]
        for measure, ax in (("onset_theta", axes[0]), ("total_slip", axes[1])):
            sel = model[model["measure"] == measure].sort_values(p)
            ax.plot(sel[p], sel["value_a"].astype(float), "o-", label="model (rigid walls)")
            ax.set_xlabel(p)
        axes[0].set_ylabel(r"onset of slip, $\theta$")
        axes[1].set_ylabel(r"total slip at $\theta_{\rm end}$ ($m g / k_n$)")
        vs_rigid = ok[ok["pair"].str.startswith("model, rigid walls vs ")]
        dem_on = vs_rigid[vs_rigid["measure"] == "onset theta"]
        dem_slip = vs_rigid[vs_rigid["measure"].str.startswith("total slip, theta=")
                            & (vs_rigid["theta"].astype(float) == vs_rigid["theta_end"].astype(float))]
        for ax, sel in ((axes[0], dem_on), (axes[1], dem_slip)):
            for pair, g in sel.groupby("pair"):
                g = g.sort_values(p)
                ax.plot(g[p], g["value_b"].astype(float), "s--", label=pair.split(" vs ")[1])
            ax.legend(fontsize=7)
        asserted = ok[ok["pass"].notna() & (ok["tolerance"] != "model")]
        if not asserted.empty:
            share = asserted.assign(passed=asserted["pass"].astype(bool)).groupby(["pair", p])["passed"].mean()
            for pair, s in share.groupby(level=0):
                axes[2].plot(s.index.get_level_values(1), s.values, "o-", label=pair)
            axes[2].set_ylim(0, 1.05)
            axes[2].legend(fontsize=6)
        axes[2].set_xlabel(p)
        axes[2].set_ylabel("share of asserted measures passing")
        fig.suptitle(f"trends against {p}\n{conditions}", fontsize=9)
        name = f"trend_{p}.png"
        infra.save_figure(fig, path_of(name), dpi=120)
        plt.close(fig)
        figs[p] = name
    return figs
