"""Figures 3(a-c) and 4 of the paper, drawn as the paper draws them: xi and eta shown as
orthogonal axes (i to the right, j up), so the free surface is the anti-diagonal."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import (
    LineCollection,
    PatchCollection,  # noqa: E402
)
from matplotlib.colors import LinearSegmentedColormap  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from . import infra  # noqa: E402
from .equilibrium import initial_state, linear_response
from .gear import uniform_shear
from .observables import friction_angle, particle_stress, project_null_mode  # noqa: E402
from .operators import loaded_sites
from .outdir import OutputFolder
from .scene import RUN, paper_scene  # noqa: E402
from .simulate import check_run, simulate
from .solver import LinearSolver


def lattice_image(lat, values_at, ij):
    """(L, L) image with ``values_at`` placed at lattice positions ``ij = (i, j)``; NaN elsewhere."""
    img = np.full((lat.L, lat.L), np.nan)
    img[ij[1], ij[0]] = values_at
    return img


def draw_map(ax, img, title, cmap="gray_r", label="", vmin=None, vmax=None):
    im = ax.imshow(img, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
    ax.set_xlabel(r"$i = \xi / 2a$")
    ax.set_ylabel(r"$j = \eta / 2a$")
    ax.set_title(title, fontsize=10)
    cb = plt.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    cb.set_label(label)
    return im


def eta_slip_image(lat, Psi, Psi0):
    """``Psi_eta - Psi_eta^0`` at the lower site of every eta contact (Figs. 3(c) and 4)."""
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    return lattice_image(lat, (Psi - Psi0)[e], (ci[e], cj[e]))


def fig_friction_angle(ax, res, theta):
    s = res.state(theta)
    S = particle_stress(res.ops, s.N, s.T, q=s.q, theta=s.theta)
    lat = res.ops.lat
    draw_map(ax, lattice_image(lat, friction_angle(S), (lat.i, lat.j)),
             rf"(a) internal friction angle $\phi_c$, $\theta$ = {s.theta:g}", label=r"$\phi_c$ (degrees)")


SUBTRACT = ("uniform-shear", "no-slip")
# the paper's shading of Fig. 3(b): counter-clockwise darker; its light end stays off the white page
CCW_DARKER = LinearSegmentedColormap.from_list("ccw_darker", ["0.93", "0.0"])


def deformation_field(res, theta, subtract: str = "uniform-shear", fill: float = 1.5):
    """The arrays behind Fig. 3(b): the lattice's deformation at ``theta`` with a reference taken
    off, and the rotations, in the orthogonalized display (U along i, V along j).

    ``subtract='uniform-shear'`` (default, the paper's recipe): the initial state (``q^0``,
    ``Phi^0 = 0``) and the least-squares uniform shear of what is left
    (``linmodel.gear.uniform_shear``: the affine displacement and the rotation ``phi_fit`` a
    uniform shear gives the particles, ``-theta/2`` in the no-slip state). ``phi`` is then
    ``Phi - phi_fit``, counter-clockwise positive. ``'no-slip'``: the state the wall would
    produce if nothing had slipped, ``q^0 + theta q^1`` (linmodel.equilibrium.linear_response):
    what is left is what the slips made (continuous where contacts stick, kinked across the
    zones), but its ``phi`` carries minus the no-slip state's gear (alternating) rotation at the
    two corners where the free surface meets a wall, which the slips near the surface have
    relaxed (docs/figures.md): there it is no rotation of the particles.

    The null mode is removed as in the output (``project_null_mode``). The displacement is
    magnified by ``scale`` so that its 99th percentile is ``fill`` lattice spacings. Returns a
    dict: ``X, Y`` displayed centres, ``u, v`` (the unmagnified displacement), ``phi``,
    ``scale``, ``phi_lim`` (symmetric colour limit, 98th percentile of ``|phi|``),
    ``phi_fit``, ``subtract``, ``theta``.
    """

    if subtract not in SUBTRACT:
        raise ValueError(f"subtract must be one of {SUBTRACT}, got {subtract!r}")
    s = res.state(theta)
    ops, lat = res.ops, res.ops.lat
    n = lat.n_sites
    q = project_null_mode(ops, s.q)
    q0 = initial_state(ops).q0
    if subtract == "no-slip":
        q1 = linear_response(ops, LinearSolver(ops.K).solve)
        d = q - project_null_mode(ops, q0 + s.theta * q1)
        u, v, phi = d[:n], d[n : 2 * n], d[2 * n :]
        phi_fit = 0.0
    else:
        du, dv = q[:n] - q0[:n], q[n : 2 * n] - q0[n : 2 * n]
        U_fit, V_fit, phi_fit, _ = uniform_shear(lat, ops.scene.a0, du, dv)
        u, v = du - U_fit, dv - V_fit
        phi = q[2 * n :] - q0[2 * n :] - phi_fit
        phi[~loaded_sites(lat, ops.loadable)] = 0.0  # a site without contacts: rotation undetermined
    amp = np.percentile(np.hypot(u, v), 99)
    scale = fill / amp if amp > 0 else 1.0
    lim = np.percentile(np.abs(phi), 98)
    return dict(X=lat.i + scale * u, Y=lat.j + scale * v, u=u, v=v, phi=phi, scale=scale,
                phi_lim=lim if lim > 0 else 1.0, phi_fit=phi_fit, subtract=subtract, theta=s.theta)


def fig_deformation(ax, res, theta, subtract: str = "uniform-shear", fill: float = 1.5, tag: str = "(b)"):
    """Fig. 3(b): the lattice lines (xi and eta contacts) through the displaced centres of
    ``deformation_field``, each particle a disk shaded by its rotation, with a colorbar: grey,
    counter-clockwise darker, as the paper shades it (``'uniform-shear'``), or blue-red
    (``'no-slip'``, the project's variant)."""

    f = deformation_field(res, theta, subtract=subtract, fill=fill)
    lat = res.ops.lat
    X, Y = f["X"], f["Y"]
    seg = np.stack([np.column_stack([X[lat.c1], Y[lat.c1]]), np.column_stack([X[lat.c2], Y[lat.c2]])], axis=1)
    paper = f["subtract"] == "uniform-shear"
    ax.add_collection(LineCollection(seg, colors="0.55" if paper else "0.15", linewidths=0.5, zorder=1))
    pc = PatchCollection([Circle((x, y), 0.3) for x, y in zip(X, Y)], cmap=CCW_DARKER if paper else "RdBu_r",
                         edgecolor="none", zorder=2)
    pc.set_array(f["phi"])
    pc.set_clim(-f["phi_lim"], f["phi_lim"])
    ax.add_collection(pc)
    cb = plt.colorbar(pc, ax=ax, fraction=0.046, pad=0.04, extend="both")
    if paper:
        what = rf"$\Phi - \Phi_{{\rm shear}}$, $\Phi_{{\rm shear}}$ = {f['phi_fit']:.3g}"
    else:
        what = r"$\Phi - \Phi_{\rm no\,slip}$"
    cb.set_label(what + r" ($m g / (2a\,k_n)$, counter-clockwise $> 0$)")
    ax.set_xlim(-2, lat.L + 1)
    ax.set_ylim(-2, lat.L + 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$i = \xi / 2a$")
    ax.set_ylabel(r"$j = \eta / 2a$")
    off = "initial state and fitted uniform shear" if paper else "the no-slip state"
    ax.set_title(f"{tag} deformation minus {off}\n"
                 rf"displacement drawn $\times${f['scale']:.3g}; $\theta$ = {f['theta']:g}", fontsize=9)
    return f


def fig3b(res, theta, fill: float = 1.5):
    """Fig. 3(b) as a figure: (b) the paper's recipe, (b') the no-slip state taken off, with a
    caption naming the magnifications and the corners' explanation."""

    fig, axs = plt.subplots(1, 2, figsize=(17.0, 8.4))
    fb = fig_deformation(axs[0], res, theta, "uniform-shear", fill, tag="(b)")
    fn = fig_deformation(axs[1], res, theta, "no-slip", fill, tag="(b')")
    fig.text(0.5, 0.015,
             f"Displacements (in $m g / k_n$, lattice spacing $2a$ = 1) drawn scaled by "
             f"$\\times${fb['scale']:.3g} in (b) and $\\times${fn['scale']:.3g} in (b'), so that 99% of the particles "
             f"move less than {fill:g} spacings. (b): the paper's recipe, shaded counter-clockwise darker. (b'): the\n"
             "slips' own part, blue-red; its checkerboards at the two corners where the free surface meets a wall are "
             "minus the no-slip state's gear rotation, which the slips relaxed (docs/figures.md).",
             ha="center", va="bottom", fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig, (fb, fn)


def fig_slip(ax, res, theta, tag="(c)"):
    s = res.state(theta)
    draw_map(ax, eta_slip_image(res.ops.lat, s.Psi, res.Psi0),
             rf"{tag} slip $\Psi_\eta - \Psi_\eta^0$, $\mu$ = {res.scene.mu:g}, $\theta$ = {s.theta:g}",
             label=r"$\Psi_\eta - \Psi_\eta^0$ ($m g / k_n$)")


def make_figures(out: Path, L: int = RUN.paper_L, dtheta: float = RUN.dtheta, theta: float = RUN.theta_end, progress=True,
                 overwrite: bool = False):
    """Run the paper scenes (mu = 0.5 and 0.1) and write fig3a/b/c.png and fig4.png."""

    scenes = paper_scene(0.5, L), paper_scene(0.1, L)  # bad input is found before anything is written
    check_run(theta, dtheta, [theta], "fast", "splu")
    with OutputFolder(out, "linmodel figures", overwrite=overwrite, outputs=[f"{n}.png" for n in FIGURES]) as folder:
        return _make_figures(folder, scenes, dtheta, theta, progress, simulate)


FIGURES = ("fig3a_friction_angle", "fig3b_deformation", "fig3c_slip", "fig4_slip_mu0.1")


def _make_figures(folder, scenes, dtheta, theta, progress, simulate):
    paths = []
    r5 = simulate(scenes[0], theta_end=theta, dtheta=dtheta, snapshots=[theta], progress=progress)
    for name, fn in (("fig3a_friction_angle", fig_friction_angle), ("fig3b_deformation", None),
                     ("fig3c_slip", fig_slip)):
        if fn is None:  # two panels; one lattice line per particle row must stay resolvable
            fig, _ = fig3b(r5, theta)
        else:
            fig, ax = plt.subplots(figsize=(6.4, 5.6))
            fn(ax, r5, theta)
            fig.tight_layout()
        p = folder.record(f"{name}.png")
        infra.save_figure(fig, p, dpi=150 if fn is None else 130)
        plt.close(fig)
        paths.append(p)
    r1 = simulate(scenes[1], theta_end=theta, dtheta=dtheta, snapshots=[theta], progress=progress)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    fig_slip(ax, r1, theta, tag="Fig. 4:")
    fig.tight_layout()
    p = folder.record("fig4_slip_mu0.1.png")
    infra.save_figure(fig, p, dpi=130)
    plt.close(fig)
    paths.append(p)
    return paths
