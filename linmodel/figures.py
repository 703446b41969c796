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
from matplotlib.patches import Circle  # noqa: E402

from . import infra  # noqa: E402
from .equilibrium import initial_state, linear_response
from .observables import friction_angle, particle_stress, project_null_mode  # noqa: E402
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


def deformation_field(res, theta, subtract: str = "no-slip", fill: float = 1.5):
    """The arrays behind Fig. 3(b): the lattice's deformation at ``theta`` with the initial state
    and the uniform shear taken off, and the rotations, in the orthogonalized display (U along i,
    V along j).

    ``subtract='no-slip'`` (default) takes off the state the wall would produce if nothing had
    slipped, ``q^0 + theta q^1`` (linmodel.equilibrium.linear_response): Sec. 4's uniform shear
    ``v' = -theta i`` is that state in the reduced model, and in the full one it also carries
    the elastic, non-affine response of the wall rows and the surface (at L = 100, theta = 20,
    the 99th percentile of the displacement left by an affine fit is 110, four times that of
    the slips' own part). What is left is the deformation the slips made: it is continuous
    where contacts stick and breaks across the shear zones, which show as kinks of the lattice
    lines. ``'affine'`` takes off the best affine field instead. ``Phi`` gets the same
    subtraction (the no-slip rotation is mostly the shear's rigid part, ``-theta/2``), so the
    colour shows the rotation the slips made, counter-clockwise positive.

    The displacement is magnified so that its 99th percentile is ``fill`` lattice spacings: a
    few particles move more than the bulk and would set the scale otherwise. Returns a dict:
    ``X, Y`` displayed centres, ``u, v`` (the unmagnified displacement), ``phi``, ``scale``,
    ``phi_lim`` (symmetric colour limit, 98th percentile of ``|phi|``), ``subtract``.
    """

    if subtract not in ("no-slip", "affine"):
        raise ValueError(f"subtract must be 'no-slip' or 'affine', got {subtract!r}")
    s = res.state(theta)
    ops, lat = res.ops, res.ops.lat
    n = lat.n_sites
    q = project_null_mode(ops, s.q)
    q0 = initial_state(ops).q0
    if subtract == "no-slip":
        q1 = linear_response(ops, LinearSolver(ops.K).solve)
        d = q - project_null_mode(ops, q0 + s.theta * q1)
        u, v, phi = d[:n], d[n : 2 * n], d[2 * n :]
    else:
        A = np.column_stack([np.ones(n), lat.i, lat.j]).astype(float)
        du, dv = q[:n] - q0[:n], q[n : 2 * n] - q0[n : 2 * n]
        u = du - A @ np.linalg.lstsq(A, du, rcond=None)[0]
        v = dv - A @ np.linalg.lstsq(A, dv, rcond=None)[0]
        phi = q[2 * n :]
    amp = np.percentile(np.hypot(u, v), 99)
    scale = fill / amp if amp > 0 else 1.0
    lim = np.percentile(np.abs(phi), 98)
    return dict(X=lat.i + scale * u, Y=lat.j + scale * v, u=u, v=v, phi=phi, scale=scale,
                phi_lim=lim if lim > 0 else 1.0, subtract=subtract, theta=s.theta)


def fig_deformation(ax, res, theta, subtract: str = "no-slip", fill: float = 1.5):
    """Fig. 3(b): the lattice lines (xi and eta contacts) through the displaced centres of
    ``deformation_field``, each particle a disk coloured by its rotation, with a colorbar."""

    f = deformation_field(res, theta, subtract=subtract, fill=fill)
    lat = res.ops.lat
    X, Y = f["X"], f["Y"]
    seg = np.stack([np.column_stack([X[lat.c1], Y[lat.c1]]), np.column_stack([X[lat.c2], Y[lat.c2]])], axis=1)
    ax.add_collection(LineCollection(seg, colors="0.15", linewidths=0.5, zorder=1))
    pc = PatchCollection([Circle((x, y), 0.3) for x, y in zip(X, Y)], cmap="RdBu_r", edgecolor="none", zorder=2)
    pc.set_array(f["phi"])
    pc.set_clim(-f["phi_lim"], f["phi_lim"])
    ax.add_collection(pc)
    cb = plt.colorbar(pc, ax=ax, fraction=0.046, pad=0.04, extend="both")
    what = r"$\Phi - \Phi_{\rm no\,slip}$" if f["subtract"] == "no-slip" else r"$\Phi$"
    cb.set_label(what + r" (counter-clockwise $> 0$, units $mg/k_n$)")
    ax.set_xlim(-2, lat.L + 1)
    ax.set_ylim(-2, lat.L + 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$i = \xi / 2a$")
    ax.set_ylabel(r"$j = \eta / 2a$")
    off = "the no-slip state" if f["subtract"] == "no-slip" else "initial state and best affine field"
    ax.set_title(rf"(b) deformation minus {off}, $\times${f['scale']:.3g}; $\theta$ = {f['theta']:g}",
                 fontsize=9)
    return f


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
    for name, fn in (("fig3a_friction_angle", fig_friction_angle), ("fig3b_deformation", fig_deformation),
                     ("fig3c_slip", fig_slip)):
        big = fn is fig_deformation  # one lattice line per particle row must stay resolvable
        fig, ax = plt.subplots(figsize=(9.0, 7.8) if big else (6.4, 5.6))
        fn(ax, r5, theta)
        fig.tight_layout()
        p = folder.record(f"{name}.png")
        infra.save_figure(fig, p, dpi=170 if big else 130)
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
