"""Figures 3(a-c) and 4 of the paper, drawn as the paper draws them: xi and eta shown as
orthogonal axes (i to the right, j up), so the free surface is the anti-diagonal."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from . import io  # noqa: E402
from .observables import friction_angle, particle_stress, project_null_mode  # noqa: E402
from .scene import paper_scene  # noqa: E402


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


def fig_deformation(ax, res, theta, scale=None):
    """Lattice deformation minus the initial state and the uniform shear ``v' = -theta i``;
    circles shaded by Phi (counter-clockwise darker, clockwise white)."""
    from .equilibrium import initial_state

    s = res.state(theta)
    ops, lat = res.ops, res.ops.lat
    n = lat.n_sites
    q = project_null_mode(ops, s.q)
    q0 = initial_state(ops).q0
    # the uniform shear (v' = -theta i at the wall, Sec. 4) generalised: the best affine field
    # a + b i + c j of each component, fitted and removed, leaves the non-affine part, where the
    # shear zones show as kinks
    A = np.column_stack([np.ones(n), lat.i, lat.j]).astype(float)
    du, dv = q[:n] - q0[:n], q[n : 2 * n] - q0[n : 2 * n]
    u = du - A @ np.linalg.lstsq(A, du, rcond=None)[0]
    v = dv - A @ np.linalg.lstsq(A, dv, rcond=None)[0]
    # robust scales: a few corner particles move far more than the bulk, and would hide it
    amp = np.percentile(np.hypot(u, v), 99)
    scale = scale if scale is not None else (1.5 / amp if amp > 0 else 1.0)
    phi = q[2 * n :]
    pos = phi[phi > 0]
    pref = np.percentile(pos, 98) if pos.size else 0.0  # counter-clockwise darker, clockwise white
    shade = np.clip(phi / pref, 0, 1) if pref > 0 else np.zeros_like(phi)
    X, Y = lat.i + scale * u, lat.j + scale * v
    from matplotlib.collections import LineCollection

    seg = np.stack([np.column_stack([X[lat.c1], Y[lat.c1]]), np.column_stack([X[lat.c2], Y[lat.c2]])], axis=1)
    ax.add_collection(LineCollection(seg, colors="0.55", linewidths=0.3))
    patches = [Circle((x, y), 0.3) for x, y in zip(X, Y)]
    pc = PatchCollection(patches, cmap="gray_r", edgecolor="0.3", linewidth=0.2)
    pc.set_array(shade)
    pc.set_clim(0, 1)
    ax.add_collection(pc)
    ax.set_xlim(-1, lat.L + 1)
    ax.set_ylim(-1, lat.L + 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$i = \xi / 2a$")
    ax.set_ylabel(r"$j = \eta / 2a$")
    ax.set_title(rf"(b) deformation $\times${scale:.3g} minus initial state and best uniform (affine) field;"
                 "\n" rf"shade: counter-clockwise $\Phi$, $\theta$ = {s.theta:g}", fontsize=9)


def fig_slip(ax, res, theta, tag="(c)"):
    s = res.state(theta)
    draw_map(ax, eta_slip_image(res.ops.lat, s.Psi, res.Psi0),
             rf"{tag} slip $\Psi_\eta - \Psi_\eta^0$, $\mu$ = {res.scene.mu:g}, $\theta$ = {s.theta:g}",
             label=r"$\Psi_\eta - \Psi_\eta^0$")


def make_figures(out: Path, L: int = 100, dtheta: float = 1e-4, theta: float = 20.0, progress=True,
                 overwrite: bool = False):
    """Run the paper scenes (mu = 0.5 and 0.1) and write fig3a/b/c.png and fig4.png."""
    from .outdir import OutputFolder
    from .simulate import check_run, simulate

    scenes = paper_scene(0.5, L), paper_scene(0.1, L)  # bad input is found before anything is written
    check_run(theta, dtheta, [theta], "fast", "splu")
    with OutputFolder(out, "linmodel figures", overwrite=overwrite) as folder:
        return _make_figures(folder, scenes, dtheta, theta, progress, simulate)


def _make_figures(folder, scenes, dtheta, theta, progress, simulate):
    paths = []
    r5 = simulate(scenes[0], theta_end=theta, dtheta=dtheta, snapshots=[theta], progress=progress)
    for name, fn in (("fig3a_friction_angle", fig_friction_angle), ("fig3b_deformation", fig_deformation),
                     ("fig3c_slip", fig_slip)):
        fig, ax = plt.subplots(figsize=(6.4, 5.6))
        fn(ax, r5, theta)
        fig.tight_layout()
        p = folder.record(f"{name}.png")
        io.save_figure(fig, p, dpi=130)
        plt.close(fig)
        paths.append(p)
    r1 = simulate(scenes[1], theta_end=theta, dtheta=dtheta, snapshots=[theta], progress=progress)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    fig_slip(ax, r1, theta, tag="Fig. 4:")
    fig.tight_layout()
    p = folder.record("fig4_slip_mu0.1.png")
    io.save_figure(fig, p, dpi=130)
    plt.close(fig)
    paths.append(p)
    return paths
