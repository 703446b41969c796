"""From a (Scene, Protocol) pair, a readable LIGGGHTS 3.8 input deck with its data file and
wall meshes: the same DEM experiment as ``yade_script`` on a second engine.

Files written into one directory (``write_deck``): ``in.deck`` (the input script),
``lattice.data`` (the disks, ``read_data``), ``xi_wall.stl`` and ``eta_wall.stl`` (the
walls). The deck writes its raw output (LIGGGHTS dumps, one file per frame, and the
``DEM_*`` marker lines on stdout) under ``dump/``; ``liggghts_runner`` turns it into the
shared on-disk format (``meta.json``, ``history.csv``, ``snap_*.npz``) that
``dem_reference.reader`` reads for either engine.

How the scene is represented (the choices the YADE side makes differently are marked *):

* Frame*: the engine's frame is the model's frame moved so that the pivot of the turning
  wall is the origin and turned so that the turning wall lies on the x axis (identity
  rotation when the xi-wall turns). LIGGGHTS turns a mesh by adding an increment to every
  node each step; with the wall on y = 0 the node coordinate normal to the wall is of the
  size of the displacement itself, so round-off cannot bend the wall (off the axis the
  increments are ~100 ulp of the coordinate and their rounding is systematic). The runner
  maps everything back to the model's frame.
* True 2-D disks: ``dimension 2``, ``boundary f f p``, ``fix enforce2d`` last; mass is
  density times area, the integrator uses the disk inertia ``m a^2 / 2`` (as YADE).
* Only the model's contacts: disks of even ``i + j`` are atom type 1, odd ones type 2;
  lattice neighbours always differ in parity, the diagonal pairs ``(i+1, j)-(i, j+1)``
  never do, so ``neigh_modify exclude type 1 1 exclude type 2 2`` removes exactly them
  (and any farther pair) from the pair neighbour list (type 3 is the walls).
* Contact law: ``hooke/stiffness`` with ``k_n``, ``k_t = scene.kt k_n``, Coulomb ``mu``;
  frictionless mesh walls of ``kw k_n`` (``scene.kw`` or ``protocol.kw_rigid``, as YADE).
* Damping*: LIGGGHTS has no Cundall local damping. Contacts get normal and tangential
  dashpots at a fraction ``zeta`` of critical (per contact); they act on relative
  velocities only, so a steady rotation leaves a lag of ``~zeta sqrt(m_eff/k)`` in time,
  i.e. ``~3e-4`` theta at the default rate. A global drag (``fix viscous``) damps the
  slow collective modes the dashpots cannot reach: strong while settling (frictionless,
  so it cannot bias T), weak while the wall turns (it lags by ``gamma / omega^2``).
* Protocol: settle frictionless until the unbalanced force is below ``settle_tol``;
  friction on (``coefficientFriction`` redefined) with every shear history zero (a
  frictionless contact keeps none); turn the wall at a constant rate, an exact number of
  time steps per ``history_dtheta``, so every history theta and snapshot lands on a step.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from linmodel.scene import Scene

from .protocol import Protocol
from .yade_script import ScriptError, script_params, start_displacements

DECK = "in.deck"
DATA = "lattice.data"
MESH = {"xi": "xi_wall.stl", "eta": "eta_wall.stl"}
DUMP_DIR = "dump"
KIND = {"xi": 0, "eta": 1, "diag": 2, "xi-wall": 3, "eta-wall": 4, "other": 5}
WALL_BODY = {"xi": 0, "eta": 1}      # body ids of the walls in the shared format
BODY_OFFSET = 1                      # body id = LIGGGHTS atom id + 1 = lattice index + 2 (as YADE)


class DeckError(ScriptError):
    """A scene or protocol the LIGGGHTS deck cannot represent."""


@dataclasses.dataclass(frozen=True)
class LiggghtsOptions:
    """What the LIGGGHTS side chooses where YADE uses local damping (see the module doc).

    zeta            normal dashpot damping as a fraction of critical, per contact (walls
                    too), all the time
    zeta_t          tangential dashpot, same units. Default 0: LIGGGHTS adds it only while a
                    contact sticks, and ``compute pair/gran/local`` re-evaluates the law at the
                    end of the step, so with it a sliding contact can be reported at
                    ``|F_t| = mu F_n (1 + 1e-2)`` and a frictionless one with ``F_t != 0``
    viscous_settle  global drag while settling, in units of ``sqrt(k_n / m)`` (per mass)
    viscous_turn    global drag while the wall turns, same units
    rate            wall angular rate in rad per time unit; None: ``protocol.rate``
    settle_chunk    steps between checks of the settling criterion
    check_every     history intervals between stability checks while turning
    skin            neighbour skin in units of 2a
    """

    zeta: float = 0.3
    zeta_t: float = 0.0
    viscous_settle: float = 0.02
    viscous_turn: float = 0.002
    rate: float | None = None
    settle_chunk: int = 2000
    check_every: int = 10
    skin: float = 0.2

    def __post_init__(self):
        for name in ("zeta", "zeta_t"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise DeckError(f"{name} (dashpot fraction of critical) must be in [0, 1), got {getattr(self, name)}")
        for name in ("viscous_settle", "viscous_turn"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise DeckError(f"{name} must be >= 0, got {v}")
        if self.rate is not None and not (math.isfinite(self.rate) and self.rate > 0):
            raise DeckError(f"rate must be > 0 rad per time unit, got {self.rate}")
        for name in ("settle_chunk", "check_every"):
            if int(getattr(self, name)) < 1:
                raise DeckError(f"{name} must be >= 1")
        if not 0.0 < self.skin < 0.5:
            raise DeckError(f"skin must be in (0, 0.5) diameters, got {self.skin}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LiggghtsOptions":
        return cls(**d)

    def replace(self, **kw) -> "LiggghtsOptions":
        return dataclasses.replace(self, **kw)


@dataclasses.dataclass(frozen=True)
class Frame:
    """Engine frame: ``p_lig = R (p_model - pivot)``; vectors ``v_lig = R v_model``."""

    R: np.ndarray
    pivot: np.ndarray

    def to_lig(self, p):
        return (np.asarray(p, float) - self.pivot) @ self.R.T

    def to_model(self, p):
        return np.asarray(p, float) @ self.R + self.pivot

    def vec_to_model(self, v):
        return np.asarray(v, float) @ self.R


def _rot(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Everything about the scene's geometry the deck and the post-processing share."""

    scene: Scene
    protocol: Protocol
    options: LiggghtsOptions

    # --- model frame ------------------------------------------------------------------------
    @property
    def a(self):
        return self.protocol.units.a

    @property
    def D(self):
        return self.protocol.units.diameter

    @property
    def sites(self):
        L = self.scene.L
        return [(i, j) for j in range(L) for i in range(L - j)]   # linmodel.lattice order

    def ref_positions(self):
        xi, eta = np.array(self.scene.xi), np.array(self.scene.eta)
        ij = np.array(self.sites, float)
        return self.D * (ij[:, :1] * xi + ij[:, 1:] * eta)

    def wall_dirs(self, wall):
        """(tangent, inward normal, foot of the wall particle (0,0)) in the model frame."""
        sc = self.scene
        t = np.array(sc.xi if wall == "xi" else sc.eta)
        n = np.array(sc.xi_perp if wall == "xi" else sc.eta_perp)
        return t, n, -self.a * n

    @property
    def pivot(self):
        return self.wall_dirs(self.scene.rotating)[2]

    @property
    def spin(self):
        """+1: counter-clockwise. The V opens: the xi-wall turns clockwise, the eta-wall ccw."""
        return -1.0 if self.scene.rotating == "xi" else 1.0

    @property
    def frame(self) -> Frame:
        ang = 0.0 if self.scene.rotating == "xi" else -self.scene.a0
        return Frame(R=_rot(ang), pivot=self.pivot)

    @property
    def rad_per_theta(self):
        u = self.protocol.units
        return u.m * u.g / (u.diameter * u.kn)

    def wall_frame(self, alpha):
        """Turning wall's current tangent and inward normal (model frame) after opening alpha."""
        t, n, _ = self.wall_dirs(self.scene.rotating)
        r = _rot(self.spin * alpha)
        return r @ t, r @ n

    def wall_normal(self, wall, alpha):
        return self.wall_frame(alpha)[1] if wall == self.scene.rotating else self.wall_dirs(wall)[1]

    # --- material and time step ---------------------------------------------------------------
    @property
    def kw(self):
        return self.protocol.kw_for(self.scene)

    @property
    def inertia(self):
        u = self.protocol.units
        return 0.5 * u.m * self.a ** 2

    def omega_max(self):
        """Gershgorin bound of the largest eigenfrequency (as the YADE script)."""
        u, kt, kw = self.protocol.units, self.scene.kt, self.kw
        cd = 1.0 + kt + kt * self.a * math.sqrt(u.m / self.inertia)
        c0 = abs(math.cos(self.scene.a0))
        return math.sqrt(u.kn / u.m * max(2 * 4 * cd, 2 * 3 * cd + kw, 2 * 2 * cd + kw * (1 + c0)))

    def dashpots(self):
        """(c_disk_disk, c_disk_wall) normal dashpot coefficients, force per velocity."""
        u, z = self.protocol.units, self.options.zeta
        return 2 * z * math.sqrt(u.kn * 0.5 * u.m), 2 * z * math.sqrt(self.kw * u.kn * u.m)

    def dt(self):
        """Stable step of the damped oscillator at the bound: ``2/w (sqrt(1+z^2) - z)``, with
        ``z = c / (2 m w)`` from a Gershgorin bound ``c`` of the dashpots (same counting)."""
        w = self.omega_max()
        u = self.protocol.units
        c_dd, c_dw = self.dashpots()
        cd = c_dd * (1.0 + self.options.zeta_t / max(self.options.zeta, 1e-300) * math.sqrt(self.scene.kt))
        c0 = abs(math.cos(self.scene.a0))
        c = max(2 * 4 * cd, 2 * 3 * cd + c_dw, 2 * 2 * cd + c_dw * (1 + c0)) / u.m
        z = 0.5 * c / w
        return self.protocol.dt_safety * 2.0 / w * (math.sqrt(1.0 + z * z) - z)

    @property
    def rate(self):
        return self.options.rate if self.options.rate is not None else self.protocol.rate

    def turning_plan(self):
        """(steps per history interval, omega, number of intervals, snapshot interval indices)."""
        p = self.protocol
        h = p.history_dtheta
        n_int = p.theta_end / h
        if abs(n_int - round(n_int)) > 1e-9:
            raise DeckError(f"theta_end = {p.theta_end} must be a multiple of history_dtheta = {h} "
                            "(the deck turns the wall an exact number of steps per history interval)")
        n_int = int(round(n_int))
        snaps = {}
        for t in p.snapshots:
            k = t / h
            if abs(k - round(k)) > 1e-9:
                raise DeckError(f"snapshot theta {t} is not a multiple of history_dtheta = {h}")
            snaps[int(round(k))] = t
        dt = self.dt()
        dalpha = h * self.rad_per_theta
        n_h = max(1, math.ceil(dalpha / (self.rate * dt) - 1e-9))
        omega = dalpha / (n_h * dt)
        return n_h, omega, n_int, snaps

    # --- the mean contact force of the model's settled state (settling criterion scale) ------
    def model_mean_contact_force(self):
        from linmodel.equilibrium import initial_state, wall_reactions
        from linmodel.operators import build_operators

        model = dataclasses.replace(self.scene, kw=self.kw, walls="sliding")
        ops = build_operators(model)
        st = initial_state(ops)
        Rx, Re = wall_reactions(ops, st.N0, st.T0, st.q0, 0.0)
        f = np.concatenate([np.abs(st.N0), np.abs(np.asarray(Rx)).ravel(), np.abs(np.asarray(Re)).ravel()])
        return float(f.mean()) * self.protocol.units.force

    # --- bounding box ---------------------------------------------------------------------------
    def wall_nodes(self, wall):
        """Mesh nodes along a wall (model frame): squares of side 2a with edges at s = k + 1/4
        (contacts at integer s stay well inside one triangle)."""
        t, n, foot = self.wall_dirs(wall)
        s = np.arange(-1.75, self.scene.L + 0.25 + 1e-9, 1.0) * self.D
        return foot + s[:, None] * t


def deck_params(scene: Scene, protocol: Protocol, options: LiggghtsOptions) -> dict:
    """Every number the deck uses (the YADE script's parameters plus the LIGGGHTS ones)."""
    if protocol.rate_elastic is not None:
        raise DeckError("rate_elastic is not supported by the LIGGGHTS deck (it needs the state's "
                        "Coulomb ratios inside the engine); use rate_elastic=None")
    try:
        p = script_params(scene, protocol)
    except ScriptError as e:
        raise DeckError(str(e)) from None
    g = Geometry(scene, protocol, options)
    n_h, omega, n_int, snaps = g.turning_plan()
    p.update(engine="liggghts", liggghts=options.to_dict(), dt=g.dt(), omega=omega,
             steps_per_history=n_h, n_history=n_int, rate_used=g.rate,
             frame_R=g.frame.R.tolist(), frame_pivot=g.frame.pivot.tolist(),
             mean_contact_force=g.model_mean_contact_force())
    return p


# --- files -------------------------------------------------------------------------------------
def _fmt(x):
    return f"{x:.17g}"


def data_text(g: Geometry) -> str:
    u = g.protocol.units
    fr = g.frame
    ref = g.ref_positions()
    pos = ref.copy()
    if g.protocol.settle_start == "model":
        pos = pos + start_displacements(g.scene, g.protocol)
    lig = fr.to_lig(pos)
    nodes = np.vstack([fr.to_lig(g.wall_nodes(w)) for w in ("xi", "eta")] + [lig])
    lo, hi = nodes.min(axis=0) - 2.0 * g.D, nodes.max(axis=0) + 2.0 * g.D
    density = u.m / (math.pi * g.a ** 2)   # 2-D: mass = density * area
    lines = [f"LIGGGHTS data file: {g.scene.n_sites} disks of Kitsunezaki's V-container "
             f"(dem_reference.liggghts_deck); columns: id type diameter density x y z",
             "", f"{g.scene.n_sites} atoms", "3 atom types", "",
             f"{_fmt(lo[0])} {_fmt(hi[0])} xlo xhi", f"{_fmt(lo[1])} {_fmt(hi[1])} ylo yhi",
             f"{_fmt(-0.5 * g.D)} {_fmt(0.5 * g.D)} zlo zhi", "", "Atoms", ""]
    include_diag = g.protocol.include_diagonal
    for k, ((i, j), p) in enumerate(zip(g.sites, lig)):
        typ = 1 if (include_diag or (i + j) % 2 == 0) else 2
        lines.append(f"{k + 1} {typ} {_fmt(g.D)} {_fmt(density)} {_fmt(p[0])} {_fmt(p[1])} 0")
    return "\n".join(lines) + "\n"


def stl_text(g: Geometry, wall: str) -> str:
    """ASCII STL of one wall: a strip of near-square triangles spanning the periodic z."""
    fr = g.frame
    nodes = fr.to_lig(g.wall_nodes(wall))
    n_in = g.wall_dirs(wall)[1] @ fr.R.T
    z0, z1 = -0.5 * g.D, 0.5 * g.D
    out = [f"solid {wall}_wall"]

    def facet(p1, p2, p3):
        out.append(f"  facet normal {_fmt(n_in[0])} {_fmt(n_in[1])} 0")
        out.append("    outer loop")
        for p in (p1, p2, p3):
            out.append(f"      vertex {_fmt(p[0])} {_fmt(p[1])} {_fmt(p[2])}")
        out.append("    endloop")
        out.append("  endfacet")

    for a, b in zip(nodes[:-1], nodes[1:]):
        A0, A1 = (a[0], a[1], z0), (a[0], a[1], z1)
        B0, B1 = (b[0], b[1], z0), (b[0], b[1], z1)
        facet(A0, B0, B1)
        facet(A0, B1, A1)
    out.append(f"endsolid {wall}_wall")
    return "\n".join(out) + "\n"


def _matrix(values):
    """peratomtypepair 3 values, row-major, types 1 (even disks), 2 (odd disks), 3 (walls)."""
    return " ".join(_fmt(v) for row in values for v in row)


def deck_text(scene: Scene, protocol: Protocol | None = None, options: LiggghtsOptions | None = None) -> str:
    protocol = protocol or Protocol()
    options = options or LiggghtsOptions()
    p = deck_params(scene, protocol, options)
    g = Geometry(scene, protocol, options)
    u = protocol.units
    kn, kt, kw, mu = u.kn, scene.kt * u.kn, g.kw * u.kn, scene.mu
    meff_dd, meff_dw = 0.5 * u.m, u.m
    z, zt = options.zeta, options.zeta_t
    # LIGGGHTS' gamman / gammat are per effective mass: c = gamma m_eff; critical c = 2 sqrt(k m_eff)
    gn_dd, gt_dd = 2 * z * math.sqrt(kn / meff_dd), 2 * zt * math.sqrt(kt / meff_dd)
    gn_dw, gt_dw = 2 * z * math.sqrt(kw / meff_dw), 2 * zt * math.sqrt(kt / meff_dw)

    def pair(v_dd, v_dw):
        return [[v_dd, v_dd, v_dw], [v_dd, v_dd, v_dw], [v_dw, v_dw, v_dw]]

    dt = p["dt"]
    n_h, omega, n_int, snaps = g.turning_plan()
    w0 = math.sqrt(u.kn / u.m)
    gamma_settle = options.viscous_settle * w0 * u.m
    gamma_turn = options.viscous_turn * w0 * u.m
    meanf = p["mean_contact_force"]
    n = scene.n_sites
    grav = np.array(scene.gravity) @ g.frame.R.T
    t0 = u.t0
    max_settle_chunks = max(1, math.ceil(protocol.settle_max_t0 * t0 / dt / options.settle_chunk))
    ke_bound = protocol.max_kinetic * u.m * u.g * u.diameter * n
    axis = "0 0 -1" if g.spin < 0 else "0 0 1"
    excl = "" if protocol.include_diagonal else " exclude type 1 1 exclude type 2 2"
    walls = ("rigid model walls, proxied by" if scene.kw is None else "elastic model walls,") + f" kw = {g.kw:g} kn"
    chunk = options.check_every
    n_chunks, rest = divmod(n_int, chunk)
    theta_per_step = omega * dt / g.rad_per_theta
    R = g.frame.R
    atom_fmt = "%d %d " + " ".join(["%.17g"] * 8)

    L = []
    add = L.append
    add(f"""# V-container of Kitsunezaki's lattice model: LIGGGHTS deck (generated by dem_reference.liggghts_deck)
#
# Scene: {scene.to_dict()}
# Walls: frictionless meshes; {walls}.
#
# UNITS (model's rescaled units in brackets):
#   disk diameter 2a = {u.diameter:g}   [length unit 2a]; mass m = {u.m:g}; gravity |g| = {u.g:g}   [force unit m g]
#   normal stiffness kn = {u.kn:g}, tangential kt = {scene.kt:g} kn = {kt:g}; walls {g.kw:g} kn = {kw:g}
#   displacement unit m g / kn = {u.displacement:g}; elastic time sqrt(m/kn) = {t0:g}
#   theta = 2a kn (alpha - alpha0) / (m g): theta = 1 is {g.rad_per_theta:g} rad
#   wall rate {omega:.10g} rad/time = {u.theta_rate(omega):.6g} theta/time = {u.theta_per_t0(omega):.4g} theta per sqrt(m/kn)
#   time step {dt:.6g} = {dt / t0:.4g} sqrt(m/kn); {n_h} steps per history interval of {protocol.history_dtheta:g} theta
#
# FRAME: p_engine = R (p_model - pivot), R = {np.round(R, 12).tolist()}, pivot = {g.pivot.tolist()}
#   (the {scene.rotating}-wall turns about the origin and starts on the x axis)
# ATOMS: id = 1 + linmodel lattice index (j outer, i inner); type 1: i+j even, 2: i+j odd; 3: walls.
# Run:  liggghts -in {DECK} -log dump/log.lammps > out.txt   (or mpirun --allow-run-as-root -np 2 liggghts ...)
#       python -m dem_reference.liggghts_runner ... post-processes dump/ into the shared format.

echo            none
log             {DUMP_DIR}/log.lammps
atom_style      granular
atom_modify     map array
dimension       2
boundary        f f p
newton          off
communicate     single vel yes
units           si
processors      * 1 1
read_data       {DATA}

neighbor        {options.skin * u.diameter:g} bin
# only the model's lattice contacts: same-parity pairs (the diagonals) never interact
neigh_modify    delay 0{excl}

# --- contact law: hooke/stiffness, kn and kt set directly --------------------------------
# pairs of types (1,2) are the lattice contacts; (1|2, 3) disk-wall; (1,1) (2,2) excluded
fix             m_kn all property/global kn peratomtypepair 3 {_matrix(pair(kn, kw))}
fix             m_kt all property/global kt peratomtypepair 3 {_matrix(pair(kt, kt))}
# dashpots at zeta = {z:g} (normal), {zt:g} (tangential) of critical per contact (gamma is per effective mass m/2, m)
fix             m_gn all property/global gamman peratomtypepair 3 {_matrix(pair(gn_dd, gn_dw))}
fix             m_gt all property/global gammat peratomtypepair 3 {_matrix(pair(gt_dd, gt_dw))}
# friction off while settling (the model's frictionless start); walls always frictionless
fix             m_mu all property/global coefficientFriction peratomtypepair 3 {_matrix(pair(0.0, 0.0))}
pair_style      gran model hooke/stiffness tangential history limitForce on
pair_coeff      * *
timestep        {_fmt(dt)}

# --- walls: planar meshes, the {scene.rotating}-wall turns about the origin (the pivot) --------------
fix             xiw all mesh/surface/planar file {MESH['xi']} type 3
fix             etaw all mesh/surface/planar file {MESH['eta']} type 3
fix             walls all wall/gran model hooke/stiffness tangential no_history mesh n_meshes 2 meshes xiw etaw

fix             grav all gravity {_fmt(u.g)} vector {_fmt(grav[0])} {_fmt(grav[1])} 0
fix             integr all nve/sphere
fix             drag all viscous {_fmt(gamma_settle)}
fix             twod all enforce2d

# --- measurements -------------------------------------------------------------------------
compute         pgl all pair/gran/local id force
compute         wgl all wall/gran/local id force delta
compute         ke all ke
variable        fmag atom sqrt(fx*fx+fy*fy)
compute         fsum all reduce sum v_fmag
# unbalanced force: mean |net force| on a disk over the mean contact force ({meanf:.6g} m g,
# the model's frictionless state, walls included; the runner recomputes it from the dumps)
variable        unbal equal c_fsum/({n}*{_fmt(meanf)})
variable        keatom equal c_ke/{n}
thermo_style    custom step c_ke v_unbal
thermo          {options.settle_chunk}
thermo_modify   lost error norm no
run             0
print           "DEM_SCENE L={scene.L} n={n} dt={dt:.6g} ({dt / t0:.4g} sqrt(m/kn)) kw={g.kw:g} kn"

# --- 1. settle frictionless -----------------------------------------------------------------
variable        s loop {max_settle_chunks}
label           settle
run             {options.settle_chunk} pre no post no
if "${{keatom}} > {ke_bound / n:.6g}" then "print 'DEM_ERROR unstable (settling): kinetic energy per particle ${{keatom}} > bound {ke_bound / n:.6g} m g 2a (time step too large?)'" "quit"
print           "DEM_PROGRESS settling step=$(step) unbalanced=${{unbal}}"
if "${{unbal}} < {protocol.settle_tol:g}" then "jump SELF settled"
next            s
jump            SELF settle
print           "DEM_ERROR settling did not reach unbalanced < {protocol.settle_tol:g} in {max_settle_chunks * options.settle_chunk} steps (now ${{unbal}}): time step too large or damping too small?"
quit
label           settled
print           "DEM_SETTLED step=$(step) unbalanced=${{unbal}}"

# --- 2. friction on, every shear force zero ------------------------------------------------
# with mu = 0 a contact's shear history is rescaled to zero every step, so none is carried over
fix             m_mu all property/global coefficientFriction peratomtypepair 3 {_matrix(pair(mu, 0.0))}
unfix           drag
fix             drag all viscous {_fmt(gamma_turn)}
unfix           twod
fix             twod all enforce2d
reset_timestep  0

# disk rotation angle (rad, counter-clockwise), accumulated from here (frictionless: none before)
variable        rotnew atom f_rot+omegaz*{_fmt(dt)}
fix             rot all store/state 0 omegaz
run             0
unfix           rot
fix             rot all store/state 1 v_rotnew

# --- 3. turn the wall: {n_h} steps per {protocol.history_dtheta:g} theta, {n_int} intervals -----------------
# theta = step * omega * dt / (rad per theta)
variable        theta equal step*{theta_per_step:.17g}
variable        omega equal {_fmt(omega)}
fix             turn all move/mesh mesh {scene.rotating}w rotate/variable origin 0 0 0 axis {axis} omega v_omega
unfix           twod
fix             twod all enforce2d

# one frame per history interval (files named by the step since the friction switch)
dump            d_atoms all custom {n_h} {DUMP_DIR}/atoms.*.txt id type x y vx vy omegaz fx fy f_rot
dump_modify     d_atoms sort id format "{atom_fmt}"
dump            d_pairs all local {n_h} {DUMP_DIR}/pairs.*.txt c_pgl[1] c_pgl[2] c_pgl[4] c_pgl[5]
dump_modify     d_pairs format "%.0f %.0f %.17g %.17g"
dump            d_walls all local {n_h} {DUMP_DIR}/walls.*.txt c_wgl[1] c_wgl[3] c_wgl[4] c_wgl[5] c_wgl[7]
dump_modify     d_walls format "%.0f %.0f %.17g %.17g %.17g"
thermo_style    custom step v_theta c_ke v_unbal
thermo          {n_h * chunk}
""")
    if n_chunks:
        add(f"""variable        k loop {n_chunks}
label           turning
run             {n_h * chunk}
if "${{keatom}} > {ke_bound / n:.6g}" then "print 'DEM_ERROR unstable (rotation): kinetic energy per particle ${{keatom}} > bound {ke_bound / n:.6g} m g 2a at theta ${{theta}}'" "quit"
print           "DEM_PROGRESS theta=${{theta}} step=$(step) unbalanced=${{unbal}}"
next            k
jump            SELF turning
""")
    if rest:
        add(f"run             {n_h * rest}\n")
    if n_int == 0:
        add("run             0\n")
    add('print           "DEM_DONE theta=${theta} step=$(step)"\n')
    return "".join(L)


def write_deck(scene: Scene, protocol: Protocol | None, directory, options: LiggghtsOptions | None = None) -> Path:
    """Write ``in.deck``, ``lattice.data`` and the two wall meshes into ``directory``."""
    protocol = protocol or Protocol()
    options = options or LiggghtsOptions()
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    (d / DUMP_DIR).mkdir(exist_ok=True)
    g = Geometry(scene, protocol, options)
    files = {DECK: deck_text(scene, protocol, options), DATA: data_text(g),
             MESH["xi"]: stl_text(g, "xi"), MESH["eta"]: stl_text(g, "eta")}
    for name, text in files.items():
        tmp = d / (name + ".part")
        tmp.write_text(text)
        tmp.replace(d / name)
    return d / DECK


def input_texts(scene: Scene, protocol: Protocol | None = None, options: LiggghtsOptions | None = None) -> dict:
    """The text of every input file (for cache keys)."""
    protocol = protocol or Protocol()
    options = options or LiggghtsOptions()
    g = Geometry(scene, protocol, options)
    return {DECK: deck_text(scene, protocol, options), DATA: data_text(g),
            MESH["xi"]: stl_text(g, "xi"), MESH["eta"]: stl_text(g, "eta")}
