"""Sec. 4's claims measured: each function returns numbers that the tests hold against the
paper's closed forms (linmodel.reduced) and that benchmarks/bench_reduced.py tabulates.

Units. The reduced variables are eq. (21)'s and eq. (26)'s; theta and psi_eta are the full
model's own (see linmodel.reduced.solver), so the only conversions are
``v' = V / sin a0``, ``eta' = h' j`` with ``h' = sqrt(k_t/2) / sin a0``,
``N'^0 = (2 mu / k_t) N^0_eta`` and ``mu' = sqrt(2/k_t) mu``. The onset at depth d (particles
above the contact) of uniform shear is therefore ``theta_c = -N'^0 = 2 mu g_eta d / k_t``, which
in units of the surface onset ``2 mu g_eta / k_t`` is d itself, at every eps; at fixed mu' it
grows like ``1/sqrt(k_t)``.
"""
from __future__ import annotations

import math

import numpy as np

from ..coulomb import coulomb_limit, onset_per_contact
from ..equilibrium import initial_state, linear_response
from ..lattice import make_lattice
from ..operators import build_operators
from ..periodic import periodic_operators
from ..scene import Scene
from ..simulate import simulate
from ..solver import LinearSolver
from ..stepping import StepContext, step_at
from .operators import reduced_grid, reduced_operators
from .solver import simulate_reduced


def h_prime(scene: Scene) -> float:
    """One lattice step in eta' (eq. (21))."""
    return math.sqrt(scene.kt / 2.0) / math.sin(scene.a0)


def scene_at(mup: float, kt: float, **kw) -> Scene:
    """A scene with ``mu = mu' sqrt(k_t / 2)`` (eq. (26)), so mu' stays fixed as k_t -> 0."""
    return Scene(kt=kt, mu=mup * math.sqrt(kt / 2.0), **kw)


def interior_mask(i, j, L, margin=3):
    """Contacts at least ``margin`` lattice steps from both walls and the far corner."""
    return (i >= margin) & (j >= margin) & (L - 1 - i >= margin)


# ---------------------------------------------------------------------------- onset
def full_onset_per_contact(scene: Scene):
    """The full model's exact onset of every eta contact if nothing slipped before it:
    ``(i, j, depth, theta_c, N0)`` (linear response, eq. (14))."""

    ops = build_operators(scene)
    st = initial_state(ops)
    q1 = linear_response(ops, LinearSolver(ops.K).solve)
    th = onset_per_contact(st.N0, ops.BN @ q1, ops.BT @ q1, scene.mu, scene.kt)
    lat = ops.lat
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    return ci[e], cj[e], lat.depth()[e], th[e], st.N0[e], th


def onset_by_depth(scene: Scene, depths=(1, 2, 4, 8, 16)):
    """Full onset against ``-N'^0`` (eq. (25) with uniform shear) contact by contact, by depth:
    rows of the median and extreme ratios over interior contacts at each depth, and where the
    first contact breaks (full model, all contacts) -- its depth and direction."""
    i, j, depth, th, N0, th_all = full_onset_per_contact(scene)
    closed = -(2 * scene.mu / scene.kt) * N0  # -N'^0 with the full model's N^0
    paper = 2 * scene.mu * scene.g_eta * depth / scene.kt  # -N'^0 with N^0 = -g_eta depth
    m_in = interior_mask(i, j, scene.L)
    rows = []
    for d in depths:
        m = m_in & (depth == d)
        if not m.any():
            continue
        r = th[m] / closed[m]
        rows.append(dict(depth=d, n=int(m.sum()), ratio_median=float(np.median(r)), ratio_min=float(r.min()),
                         ratio_max=float(r.max()), ratio_paper_N0=float(np.median(th[m] / paper[m]))))
    k = int(np.argmin(th_all))

    lat = make_lattice(scene.L)
    first = dict(theta=float(th_all[k]), depth=int(lat.depth()[k]), dir="eta" if lat.is_eta[k] else "xi",
                 i=int(lat.contact_ij()[0][k]), j=int(lat.contact_ij()[1][k]))
    k_in = np.argmin(np.where(m_in, th, np.inf))
    first_interior = dict(theta=float(th[k_in]), depth=int(depth[k_in]))
    return rows, first, first_interior


# ---------------------------------------------------------------------------- slip field in the limit
def slip_field_errors(scene: Scene, fractions=(1.5, 2.0, 3.0), steps_per_unit=1000, refine=1, N0="full"):
    """Reduced loop against the full loop at ``theta = f theta_1`` (``theta_1 = 2 mu g_eta / k_t``,
    the surface onset), both with ``dtheta = theta_1 / steps_per_unit``: relative L2 errors of
    psi_eta over all eta contacts and over the interior. With ``walls='fixed'`` the eta contacts
    along the eta-wall are no contacts of the model (``Operators.prescribed``: no spring, no
    slip) and are left out of both."""

    th1 = 2 * scene.mu * scene.g_eta / scene.kt
    snaps = [f * th1 for f in fractions]
    dth = th1 / steps_per_unit
    full = simulate(scene, theta_end=snaps[-1], dtheta=dth, snapshots=snaps, method="direct", stress=False)
    red = simulate_reduced(scene, theta_end=snaps[-1], dtheta=dth, snapshots=snaps, refine=refine, N0=N0)
    lat = full.ops.lat
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    keep = ~full.ops.prescribed[e]
    m_in = interior_mask(ci[e], cj[e], scene.L)[keep]
    rows = []
    for f, th in zip(fractions, snaps):
        s = full.state(th)
        pf = (s.Psi - full.Psi0)[e][keep]
        pr = red.psi_eta(th)[keep]
        xi_slip = float(np.abs((s.Psi - full.Psi0)[~e]).sum())
        rows.append(dict(f=f, theta=th, err_all=float(np.linalg.norm(pr - pf) / np.linalg.norm(pf)),
                         err_interior=float(np.linalg.norm((pr - pf)[m_in]) / np.linalg.norm(pf[m_in])),
                         slip_full=float(np.abs(pf).sum()), slip_reduced=float(np.abs(pr).sum()),
                         xi_slip_full=xi_slip,
                         onset_full=full.onset_theta_exact / th1, onset_reduced=red.onset_theta_exact / th1))
    return rows


def power_law_exponent(x, y):
    """Least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


# ---------------------------------------------------------------------------- eq. (29)
def slip_line_field(scene: Scene, i0: int, j_tip: int, K: float = 1.0):
    """The full model's response to a prescribed straight slip line: ``Psi_eta += K`` on the eta
    contacts ``(i0, j)``, ``j >= j_tip`` up to the free surface, at theta = 0, no Coulomb loop.

    Returns per site ``xi = i - i0``, ``eta' = h' (j - j_tip)`` (the tip at the origin) and
    ``E' = -(d_xi v', d_eta' v')`` from central differences of ``v' = dV / sin a0``."""

    ops = build_operators(scene)
    lat = ops.lat
    n = lat.n_sites
    dPsi = np.zeros(lat.n_contacts)
    ci, cj = lat.contact_ij()
    line = lat.is_eta & (ci == i0) & (cj >= j_tip)
    dPsi[line] = K
    dq = ops.expand(LinearSolver(ops.K).solve(ops.Bpsi @ dPsi), 0.0)  # response to the slip alone
    f = field_on_sites(scene, dq[n : 2 * n] / math.sin(scene.a0), i0, j_tip)
    f.update(K=K, n_line=int(line.sum()))
    return f


def reduced_slip_line_field(scene: Scene, i0: int, j_tip: int, K: float = 1.0, form: str = "eq24"):
    """The same slip line in the reduced solver (eq. (24) or 27) on the lattice's own grid."""

    g = reduced_grid(scene, refine=1)
    psi = K * ((g.ec_i == i0) & (g.ec_j >= j_tip)).astype(float)
    v = reduced_operators(g, form).solve(0.0, psi)[: g.n_nodes]
    lat = make_lattice(scene.L)
    f = field_on_sites(scene, v[g.index[lat.i, lat.j]], i0, j_tip)
    f.update(K=K)
    return f


def field_on_sites(scene: Scene, v_sites: np.ndarray, i0: int, j_tip: int) -> dict:
    """``E' = -(d_xi v', d_eta' v')`` by central differences of v' given per site (lattice order),
    with the tip ``(i0, j_tip)`` at the origin of ``(xi, eta')``."""

    lat = make_lattice(scene.L)
    v = np.full((scene.L + 2, scene.L + 2), np.nan)
    v[lat.i + 1, lat.j + 1] = v_sites
    h = h_prime(scene)
    ii, jj = lat.i + 1, lat.j + 1
    Ex = -(v[ii + 1, jj] - v[ii - 1, jj]) / 2.0
    Ey = -(v[ii, jj + 1] - v[ii, jj - 1]) / (2.0 * h)
    return dict(xi=(lat.i - i0).astype(float), eta=h * (lat.j - j_tip), Ex=Ex, Ey=Ey, h=h)


def field_decay(f: dict, r_min=2.0, r_max=8.0, n_bins=8):
    """Annulus rms of ``|E'|`` against ``r'`` from the tip; the fitted exponent, and the mean of
    ``2 pi r' |E'| / K`` (1 for eq. (29)). Sites within one column of the line are left out: the
    central difference there spans the jump of v' across the line (a delta in d_xi v')."""
    r = np.hypot(f["xi"], f["eta"])
    E = np.hypot(f["Ex"], f["Ey"])
    ok = np.isfinite(E) & (np.abs(f["xi"]) >= 2)
    edges = np.geomspace(r_min, r_max, n_bins + 1)
    rows = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = ok & (r >= a) & (r < b)
        if m.sum() < 4:
            continue
        rc = math.sqrt(a * b)
        rms = float(np.sqrt(np.mean(E[m] ** 2)))
        pred = float(np.sqrt(np.mean((f["K"] / (2 * np.pi * r[m])) ** 2)))
        rows.append(dict(r=rc, E_rms=rms, E_eq29=pred, n=int(m.sum())))
    exponent = power_law_exponent([x["r"] for x in rows], [x["E_rms"] for x in rows])
    amplitude = float(np.mean([x["E_rms"] / x["E_eq29"] for x in rows]))
    return exponent, amplitude, rows


def screening(f: dict, mup: float, r_min=2.0, r_max=8.0, n_angles=24):
    """Where ``nu . E' < 0`` (new slip screened) in the full field against eq. (29)'s half-plane
    ``eta' + mu' xi > 0`` (fraction of annulus sites whose sign agrees), and the direction of the
    largest ``nu . E'``: the angular bin (measured from -eta' toward -xi, degrees) with the largest
    mean ``r' nu . E'`` on the annulus, against eq. (29)'s ``atan(mu')``."""
    r = np.hypot(f["xi"], f["eta"])
    drive = f["Ex"] - mup * f["Ey"]
    ok = np.isfinite(drive) & (r >= r_min) & (r <= r_max) & (np.abs(f["xi"]) >= 2)
    pred = -(f["eta"] + mup * f["xi"])  # sign of nu . E' from eq. (29)
    agree = float(np.mean(np.sign(drive[ok]) == np.sign(pred[ok])))
    ang = np.degrees(np.arctan2(-f["xi"], -f["eta"]))
    edges = np.linspace(-180, 180, n_angles + 1)
    means = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = ok & (ang >= a) & (ang < b)
        means.append(np.mean((drive * r)[m]) if m.sum() >= 3 else -np.inf)
    k = int(np.argmax(means))
    return dict(sign_agreement=agree, screened_fraction=float(np.mean(drive[ok] < 0)),
                angle_max=float(0.5 * (edges[k] + edges[k + 1])), angle_bin=float(edges[1] - edges[0]),
                angle_eq29=float(np.degrees(np.arctan(mup))))


# ---------------------------------------------------------------------------- eqs. (30)-(34)
def _band(nx, ny, lx, beta, width):
    """A Gaussian band ``exp(-zeta^2 / 2 w^2)`` of ``zeta = xi - beta eta'`` (periodic), on the
    doubly periodic box ``lx x lx/beta`` whose height lets the band close on itself."""
    ly = lx / beta
    x = np.arange(nx) * lx / nx
    y = np.arange(ny) * ly / ny
    X, Y = np.meshgrid(x, y, indexing="ij")
    z = np.mod(X - beta * Y - lx / 2, lx) - lx / 2
    return np.exp(-0.5 * (z / width) ** 2), lx / nx, ly / ny


def _perturbation_drive(dpsi, dx, dy, mup):
    """``nu . dE'`` of a slip perturbation on the doubly periodic box, from eq. (27) solved by FFT:
    ``Delta dv' = -d_xi dpsi``."""
    nx, ny = dpsi.shape
    kx = 2 * np.pi * np.fft.fftfreq(nx, dx)[:, None]
    ky = 2 * np.pi * np.fft.fftfreq(ny, dy)[None, :]
    k2 = kx**2 + ky**2
    k2[0, 0] = 1.0
    vh = 1j * kx * np.fft.fft2(dpsi) / k2
    vh[0, 0] = 0.0
    dvx = np.real(np.fft.ifft2(1j * kx * vh))
    dvy = np.real(np.fft.ifft2(1j * ky * vh))
    return -dvx + mup * dvy  # nu . E' with E' = -grad v'


def critical_state_threshold(beta, mup, nx=256, ny=256, lx=64.0, width=2.0):
    # the box must be wide enough that a band's peak-to-mean ratio can exceed the threshold
    # (it is at most lx / (width sqrt(2 pi)) for this band); callers scale lx for small mu'
    """The critical state of eq. (27) (uniform slip, equality everywhere: eq. (30)'s state) perturbed by
    ``dpsi = 1 + A band(xi - beta eta')``: the smallest A at which eq. (27)'s Coulomb condition
    ``nu . dE' <= dpsi`` breaks somewhere, as the peak-to-mean ratio of dpsi (eq. (33)'s threshold)."""
    band, dx, dy = _band(nx, ny, lx, beta, width)
    m1 = band - _perturbation_drive(band, dx, dy, mup)  # margin per unit A (the uniform part adds 1)
    if m1.min() >= 0:
        return np.inf
    A = 1.0 / (-m1.min())
    return float((1 + A * band.max()) / (1 + A * band.mean()))


def critical_state_growth(beta, mup, ratio, iterations=40, nx=128, ny=128, lx=64.0, width=2.0):
    """The paper loop at fixed theta from the perturbed critical state with peak/mean ``ratio``:
    equilibrium (eq. (27)) and slip update making eq. (27)'s equality hold, repeated. Returns the
    growth of the slip perturbation's peak over its start (1 = nothing moved)."""
    band, dx, dy = _band(nx, ny, lx, beta, width)
    bm = band.mean()
    A = (ratio - 1) / (band.max() - ratio * bm)
    dpsi = 1 + A * band
    peak0 = dpsi.max() - dpsi.mean()
    for _ in range(iterations):
        margin = dpsi - _perturbation_drive(dpsi, dx, dy, mup)
        if margin.min() >= 0:
            break
        dpsi = dpsi + np.maximum(-margin, 0.0)
    return float((dpsi.max() - dpsi.mean()) / peak0)


# ---------------------------------------------------------------------------- eqs. (30)-(34), full model
def full_band_torus(scene: Scene, beta: float, n_i: int = 96, n_j: int = 128, **base):
    """The full model's torus (linmodel.periodic) in the critical state, sheared so that a band of
    ``zeta = xi - beta eta'`` closes on itself: ``shift = round(beta h' n_j)``, so the slope is
    ``beta h' n_j`` rounded to a whole column, ``beta_eff = shift / (h' n_j)``. Returns
    ``(ops, beta_eff)``."""
    h = h_prime(scene)
    shift = int(round(beta * h * n_j))
    if not 0 < abs(shift) < n_i:
        raise ValueError(f"beta = {beta} needs a shift of {beta * h * n_j:.3g} columns, outside (0, n_i = {n_i})")
    return periodic_operators(scene, n_i, n_j, shift, **base), shift / (h * n_j)


def lattice_band(ops, beta: float, width: float = 2.0) -> np.ndarray:
    """``exp(-zeta^2 / 2 w^2)`` on the torus' eta contacts, ``zeta = i - beta eta'`` at the contact's
    midpoint ``eta' = h' (j + 1/2)`` (periodic in ``n_i``): the band of eq. (31) on the lattice."""
    lat = ops.lat
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    n_i = int(lat.i.max()) + 1
    z = ci[e] - beta * h_prime(ops.scene) * (cj[e] + 0.5)
    z = np.mod(z - n_i / 2.0, n_i) - n_i / 2.0
    return np.exp(-0.5 * (z / width) ** 2)


def _eta_slip(ops, dpsi: np.ndarray) -> np.ndarray:
    Psi = np.zeros(ops.lat.n_contacts)
    Psi[ops.lat.is_eta] = dpsi
    return Psi


def _margin(ctx: StepContext, Psi: np.ndarray) -> np.ndarray:
    """Distance of every contact from its Coulomb limit (eq. (14)) after the equilibrium."""
    _, N, T = ctx.solve_state(0.0, Psi)
    return coulomb_limit(N, ctx.mu, ctx.kt) - np.abs(T)


def full_critical_state_threshold(ops, band: np.ndarray, solver=None, scale: float = 1e-6) -> dict:
    """The full model's critical state (``linmodel.periodic``) with extra slip ``dpsi = 1 + A band`` on
    the eta contacts: the smallest A at which eq. (14) fails somewhere after the equilibrium, as
    the peak-to-mean ratio of dpsi (to compare with eq. (33)).

    The response is linear, so two solves give it: the margins per unit of uniform slip ``m_u``
    and of the band ``m_b``, each the change of the Coulomb margin from the base state for a slip
    ``scale |T_b|`` times the pattern (far below the base state's forces, so that no sign flips)."""
    ctx = StepContext(ops, solver or LinearSolver(ops.K), 0.0)
    e = ops.lat.is_eta
    c = scale * float(np.abs(ops.T_b).max())
    m0 = _margin(ctx, np.zeros(ops.lat.n_contacts))
    m_u = ((_margin(ctx, _eta_slip(ops, c * np.ones(e.sum()))) - m0) / c)[e]
    m_b = ((_margin(ctx, _eta_slip(ops, c * band)) - m0) / c)[e]
    out = dict(m_uniform_min=float(m_u.min()), m_uniform_max=float(m_u.max()), eta_base_margin=float(np.abs(m0[e]).max()),
               xi_base_margin=float(m0[~e].min()))
    neg = m_b < 0
    if not neg.any():
        return dict(out, threshold=np.inf, A=np.inf)
    A = float(np.min(m_u[neg] / -m_b[neg]))
    return dict(out, A=A, threshold=float((1 + A * band.max()) / (1 + A * band.mean())))


def full_critical_state_growth(ops, band: np.ndarray, ratio: float, iterations: int = 40, solver=None,
                               scale: float = 1e-9, cap: float = 1e8) -> dict:
    """The full model's own loop at fixed theta (``linmodel.stepping.step_at``: equilibrium, eq. (14)'s
    check on every contact and the update making equality hold) from its critical state with extra
    slip ``dpsi = 1 + A band`` of peak/mean ``ratio`` on the eta contacts, repeated ``iterations``
    times or until the loop stops or the peak has grown ``cap``-fold.

    Returns the growth of the slip perturbation's peak (max minus mean of psi_eta) over its start,
    the late growth factor per iteration (geometric mean over the last ten iterations that moved),
    the last moving iteration's largest slip increment over the first's, and how many iterations
    and xi contacts slipped."""
    ctx = StepContext(ops, solver or LinearSolver(ops.K), 0.0)
    e = ops.lat.is_eta
    if not 1 <= ratio < band.max() / band.mean():
        raise ValueError(f"peak/mean {ratio} is outside what this band can have, [1, {band.max() / band.mean():.4g})")
    A = (ratio - 1) / (band.max() - ratio * band.mean())
    Psi = _eta_slip(ops, scale * float(np.abs(ops.T_b).max()) * (1 + A * band))
    peaks = [float(Psi[e].max() - Psi[e].mean())]
    incs, xi_broken, moved = [], 0, 0
    for _ in range(iterations):
        _, _, _, broken, new = step_at(ctx, 0.0, Psi)
        if not broken.any():
            break
        moved += 1
        xi_broken += int(broken[~e].sum())
        incs.append(float(np.abs(new - Psi).max()))
        Psi = new
        peaks.append(float(Psi[e].max() - Psi[e].mean()))
        if peaks[-1] / peaks[0] > cap:
            break
    m = min(10, moved)
    rate = (peaks[moved] / peaks[moved - m]) ** (1.0 / m) if m else 1.0
    return dict(growth=peaks[-1] / peaks[0], rate=float(rate), iterations_moved=moved,
                increment_ratio=incs[-1] / incs[0] if incs else 0.0, xi_broken=xi_broken)
