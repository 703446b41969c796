"""From a (Scene, Protocol) pair, a readable LIGGGHTS 3.8 input deck with its data file and
wall meshes: the same DEM experiment as the YADE scene script, on a second engine.

Files (``input_texts``, written by ``Engine.write_inputs``): ``in.deck`` (the input script),
``lattice.data`` (the disks, ``read_data``), ``xi_wall.stl`` and ``eta_wall.stl`` (the
walls). The deck writes its raw output (LIGGGHTS dumps, one file per frame, and the
``DEM_*`` marker lines on stdout) under ``dump/``; ``dem_reference.liggghts`` turns it into the
shared result (``dem_reference.fileformat``) that ``dem_reference.reader`` reads for either
engine. The deck starts with a block of ``index`` variables, so ``liggghts -var NAME VALUE``
overrides them (derived ones, such as the time step, must be changed together).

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

import numpy as np

from linmodel.scene import Scene

from ..geometry import Geometry
from ..protocol import Protocol
from .context import DeckContext, deck_context
from .datafiles import _fmt, data_text, stl_text
from .layout import DeckGeometry
from .options import DeckError, LiggghtsOptions

DECK = "in.deck"
DATA = "lattice.data"
MESH = {"xi": "xi_wall.stl", "eta": "eta_wall.stl"}
DUMP_DIR = "dump"
CHECKPOINT_DIR = "checkpoint"
# included after every chunk of the turning loop: a no-op until dem_reference writes a request
REQUEST = f"{CHECKPOINT_DIR}/request.in"


def check(scene: Scene, protocol: Protocol, options: LiggghtsOptions):
    """DeckError for what the deck cannot represent (before anything is written)."""
    if scene.walls != "sliding":
        raise DeckError("the LIGGGHTS deck has frictionless mesh walls: only walls='sliding' scenes can be run "
                        f"(got walls={scene.walls!r}; YADE runs fixed walls)")
    for name in ("rate_elastic", "rate_fast", "relax_unbalanced"):
        if getattr(protocol, name) is not None:
            raise DeckError(f"{name} is not supported by the LIGGGHTS deck (a state-driven wall needs the "
                            f"state inside the engine's loop); use {name}=None")
    DeckGeometry(Geometry(scene, protocol), options).turning_plan()


def _pairs(dd, dw):
    """peratomtypepair 3 values, row-major, types 1 (even disks), 2 (odd disks), 3 (walls)."""
    return " ".join([dd, dd, dw, dd, dd, dw, dw, dw, dw])


def _dither_text(options: LiggghtsOptions) -> str:
    if not options.dither:
        return ""
    # A hash of (atom, step), not normal(): LIGGGHTS keeps one random stream for every atom-style
    # variable, seeded once per process, which no restart file holds, so a resumed run would draw
    # other numbers. The hash needs no state, and no MPI rank sees another stream.
    return f"""# dither: a zero-mean random force per disk and step (standard deviation dither_sigma: {options.dither:g} ulp
# of the largest coordinate times m / dt^2), so that v dt varies by a fraction of an ulp from step to
# step and the rounding of x += v dt averages out instead of drifting: YADE's disks vibrate that much.
# Uniform in [-sqrt(3), sqrt(3)) sigma, from a hash of the atom id and the step (no random state)
variable        dither_amp equal 2*sqrt(3)*${{dither_sigma}}
variable        hashx atom 43758.5453*sin(12.9898*id+78.233*step+0.5)
variable        hashy atom 43758.5453*sin(39.3468*id+11.135*step+1.7)
variable        ditx atom v_dither_amp*(v_hashx-floor(v_hashx)-0.5)
variable        dity atom v_dither_amp*(v_hashy-floor(v_hashy)-0.5)
fix             dither all addforce v_ditx v_dity 0.0
"""


def _native_vtk(options: LiggghtsOptions) -> str:
    if not options.vtk_every:
        return ""
    return f"""# LIGGGHTS' own VTK output (LiggghtsOptions.vtk_every), for ParaView
variable        n_vtk equal {int(options.vtk_every)}*${{n_h}}
shell           mkdir {DUMP_DIR}/vtk
dump            d_vtk all custom/vtk ${{n_vtk}} {DUMP_DIR}/vtk/disks_*.vtk id type x y z vx vy vz fx fy fz omegaz radius
dump            d_vtk_walls all mesh/vtk ${{n_vtk}} {DUMP_DIR}/vtk/walls_*.vtk id vel xiw etaw
"""


def _deck_header(c: DeckContext) -> str:
    """The comment block that says what the deck is, and its index variables."""
    return f"""# V-container of Kitsunezaki's lattice model: LIGGGHTS deck (generated by dem_reference.liggghts.deck)
#
# Scene: {c.scene.to_dict()}
# Walls: frictionless meshes; {c.walls}.
#
# UNITS (model's rescaled units in brackets):
#   disk diameter 2a = {c.u.diameter:g}   [length unit 2a]; mass m = {c.u.m:g}; gravity |g| = {c.u.g:g}   [force unit m g]
#   normal stiffness kn = {c.u.kn:g}, tangential kt = {c.scene.kt:g} kn; walls {c.g.kw:g} kn
#   displacement unit m g / kn = {c.u.displacement:g}; elastic time sqrt(m/kn) = {c.t0:g}
#   theta = 2a kn (alpha - alpha0) / (m g): theta = 1 is {c.g.rad_per_theta:g} rad
#   wall rate {c.omega:.10g} rad/time = {c.u.theta_rate(c.omega):.6g} theta/time = {c.u.theta_per_t0(c.omega):.4g} theta per sqrt(m/kn)
#   time step {c.dt:.6g} = {c.dt / c.t0:.4g} sqrt(m/kn); {c.n_h} steps per history interval of {c.protocol.history_dtheta:g} theta
#
# FRAME: p_engine = R (p_model - pivot), R = {np.round(c.R, 12).tolist()}, pivot = {c.g.pivot.tolist()}
#   (the {c.scene.rotating}-wall turns about the origin and starts on the x axis)
# ATOMS: id = 1 + linmodel lattice index (j outer, i inner); type 1: i+j even, 2: i+j odd; 3: walls.
# Run:  liggghts -in {DECK} [-var NAME VALUE ...] > out.txt   (or mpirun --allow-run-as-root -np 2 liggghts ...)
#       python -m dem_reference run --engine liggghts ... runs it and post-processes dump/.

# --- parameters: liggghts -var NAME VALUE overrides any of them --------------------------
{c.variables}
# resuming (set by dem_reference from checkpoint/position.txt): the step of the restart file, the
# chunks of the turning loop done, the step at which settling ended; -1: a fresh run
variable        resume_step index -1
variable        resume_k index 0
variable        settle_step index -1

"""


def _deck_setup(c: DeckContext) -> str:
    """Atoms, neighbour lists, the contact law, the walls, gravity, the integrator, the measures."""
    return f"""echo            none
processors      * 1 1
if "${{resume_step}} < 0" then "jump SELF fresh_start"
# resumed: the restart file holds the atoms, their store/state values and contact histories,
# the moved meshes and the wall's elapsed time; everything else is set again below
log             {DUMP_DIR}/log.lammps append
atom_modify     map array
read_restart    {CHECKPOINT_DIR}/restart.${{resume_step}}
newton          off
jump            SELF box_ready
label           fresh_start
log             {DUMP_DIR}/log.lammps
atom_style      granular
atom_modify     map array
dimension       2
boundary        f f p
newton          off
units           si
read_data       {DATA}
label           box_ready
communicate     single vel yes

neighbor        {c.options.skin * c.u.diameter:g} bin
# only the model's lattice contacts: same-parity pairs (the diagonals) never interact
neigh_modify    delay 0{c.excl}

# --- contact law: hooke/stiffness, kn and kt set directly --------------------------------
# pairs of types (1,2) are the lattice contacts; (1|2, 3) disk-wall; (1,1) (2,2) excluded
fix             m_kn all property/global kn peratomtypepair 3 {_pairs("${kn}", "${kw}")}
fix             m_kt all property/global kt peratomtypepair 3 {_pairs("${kt}", "${kt}")}
fix             m_gn all property/global gamman peratomtypepair 3 {_pairs("${gn_dd}", "${gn_dw}")}
fix             m_gt all property/global gammat peratomtypepair 3 {_pairs("${gt_dd}", "${gt_dw}")}
# friction off while settling (the model's frictionless start); walls always frictionless
fix             m_mu all property/global coefficientFriction peratomtypepair 3 {_pairs("0", "0")}
pair_style      gran model hooke/stiffness tangential history limitForce on
pair_coeff      * *
timestep        ${{dt}}

# --- walls: planar meshes, the {c.scene.rotating}-wall turns about the origin (the pivot) --------------
fix             xiw all mesh/surface/planar file {MESH['xi']} type 3
fix             etaw all mesh/surface/planar file {MESH['eta']} type 3
# the turning wall's motion, at rest until it turns. Defined before the wall contacts: every
# setup (each run command) then zeroes the mesh velocity before the wall forces are computed.
# A restart file does not hold the mesh velocity, so a resumed run's first setup sees zero: with
# this order so does every setup of an uninterrupted run
variable        w equal 0
fix             turn all move/mesh mesh {c.scene.rotating}w rotate/variable origin 0 0 0 axis {c.axis} omega v_w
fix             walls all wall/gran model hooke/stiffness tangential no_history mesh n_meshes 2 meshes xiw etaw

fix             grav all gravity ${{grav}} vector {_fmt(c.grav[0])} {_fmt(c.grav[1])} 0
fix             integr all nve/sphere
fix             drag all viscous ${{drag_settle}}
fix             twod all enforce2d

# --- measurements -------------------------------------------------------------------------
compute         pgl all pair/gran/local id force
compute         wgl all wall/gran/local id force delta
compute         ke all ke
variable        fmag atom sqrt(fx*fx+fy*fy)
compute         fsum all reduce sum v_fmag
# unbalanced force: mean |net force| on a disk over the mean contact force ({c.meanf:.6g} m g,
# the model's frictionless state, walls included; dem_reference recomputes it from the dumps)
variable        unbal equal c_fsum/({c.n}*{_fmt(c.meanf)})
variable        keatom equal c_ke/{c.n}
thermo_style    custom step c_ke v_unbal
thermo          {c.options.settle_chunk}
thermo_modify   lost error norm no
print           "DEM_SCENE L={c.scene.L} n={c.n} dt=${{dt}} kw={c.g.kw:g} kn"
# a resumed run neither settles nor switches friction on again: its restart file is past both
if "${{resume_step}} >= 0" then "print 'DEM_SETTLED step=${{settle_step}} resumed_at=${{resume_step}}'" "jump SELF friction_on"
run             0

"""


def _deck_settle(c: DeckContext) -> str:
    """Settle frictionless until the unbalanced force is below settle_tol (or fail)."""
    return f"""# --- 1. settle frictionless -----------------------------------------------------------------
variable        s loop {c.max_settle_chunks}
label           settle
run             {c.options.settle_chunk} pre no post no
if "${{keatom}} > {c.ke_bound:.6g}" then "print 'DEM_ERROR unstable (settling): kinetic energy per particle ${{keatom}} > bound {c.ke_bound:.6g} m g 2a (time step too large?)'" "quit"
print           "DEM_PROGRESS settling step=$(step) unbalanced=${{unbal}}"
if "${{unbal}} < ${{settle_tol}}" then "jump SELF settled"
next            s
jump            SELF settle
print           "DEM_ERROR settling did not reach unbalanced < ${{settle_tol}} in {c.max_settle_chunks * c.options.settle_chunk} steps (now ${{unbal}}): time step too large or damping too small?"
quit
label           settled
print           "DEM_SETTLED step=$(step) unbalanced=${{unbal}}"
variable        settle_step delete
variable        settle_step index $(step)

"""


def _deck_friction_switch(c: DeckContext) -> str:
    """Friction on with every shear history zero; the rotation and displacement accumulators."""
    return f"""# --- 2. friction on, every shear force zero ------------------------------------------------
# with mu = 0 a contact's shear history is rescaled to zero every step, so none is carried over
label           friction_on
fix             m_mu all property/global coefficientFriction peratomtypepair 3 {_pairs("${mu}", "0")}
unfix           drag
fix             drag all viscous ${{drag_turn}}
{_dither_text(c.options)}unfix           twod
fix             twod all enforce2d

# disk rotation angle (rad, counter-clockwise), accumulated from here (frictionless: none before),
# and each disk's displacement, accumulated from the half-step velocity that nve/sphere adds to
# x, times dt: the shear springs integrate the same velocities, and the sum is never rounded to
# the ulp of a coordinate (x += v dt is, and its rounding is systematic at slow rates).
# store/state adds one increment when it is set up: a resumed run's fixes, restored from the
# restart file, must not add it again (step > resume_step)
if "${{resume_step}} >= 0" then "jump SELF resume_accumulators"
variable        rotnew atom f_rot+omegaz*${{dt}}
variable        dxa atom f_acc[1]+(vx-0.5*${{dt}}*fx/mass)*${{dt}}
variable        dya atom f_acc[2]+(vy-0.5*${{dt}}*fy/mass)*${{dt}}
reset_timestep  0
fix             rot all store/state 0 omegaz
variable        zero atom 0.0
fix             acc all store/state 0 v_zero v_zero
run             0
unfix           rot
unfix           acc
jump            SELF accumulators
# Resumed: the restart file holds these fixes' values, but LIGGGHTS 3.8 drops restart data at the
# first run and crashes creating store/state before one. So they start again from the values of
# the atom dump at resume_step (17 digits: exact), written as atomfiles by dem_reference; at that
# step (its setup) they take those values, after it the same increments as above.
label           resume_accumulators
variable        rot0 atomfile {CHECKPOINT_DIR}/rot.txt
variable        accx0 atomfile {CHECKPOINT_DIR}/accx.txt
variable        accy0 atomfile {CHECKPOINT_DIR}/accy.txt
variable        rotnew atom f_rot+omegaz*${{dt}}*(step>${{resume_step}})+(step==${{resume_step}})*v_rot0
variable        dxa atom f_acc[1]+(vx-0.5*${{dt}}*fx/mass)*${{dt}}*(step>${{resume_step}})+(step==${{resume_step}})*v_accx0
variable        dya atom f_acc[2]+(vy-0.5*${{dt}}*fy/mass)*${{dt}}*(step>${{resume_step}})+(step==${{resume_step}})*v_accy0
run             0
label           accumulators
fix             rot all store/state 1 v_rotnew
fix             acc all store/state 1 v_dxa v_dya

"""


DUMPS = ("d_atoms", "d_pairs", "d_walls")  # the frame's dumps (_deck_turning)


def _deck_turning(c: DeckContext) -> str:
    """Turn the wall: the dumps, and the loop of chunks with its stability check."""
    return f"""# --- 3. turn the wall: n_h steps per {c.protocol.history_dtheta:g} theta, {c.n_int} intervals -----------------
variable        theta equal step*${{dt}}*${{omega}}/{_fmt(c.g.rad_per_theta)}
variable        w equal ${{omega}}

# one frame per history interval (files named by the step since the friction switch)
dump            d_atoms all custom ${{n_h}} {DUMP_DIR}/atoms.*.txt id type x y vx vy omegaz fx fy f_rot f_acc[1] f_acc[2]
dump_modify     d_atoms sort id format "{c.atom_fmt}"
dump            d_pairs all local ${{n_h}} {DUMP_DIR}/pairs.*.txt c_pgl[1] c_pgl[2] c_pgl[4] c_pgl[5]
dump_modify     d_pairs format "%.0f %.0f %.17g %.17g"
dump            d_walls all local ${{n_h}} {DUMP_DIR}/walls.*.txt c_wgl[1] c_wgl[3] c_wgl[4] c_wgl[5] c_wgl[7]
dump_modify     d_walls format "%.0f %.0f %.17g %.17g %.17g"
{_native_vtk(c.options)}thermo_style    custom step v_theta c_ke v_unbal
variable        n_check equal {c.chunk}*${{n_h}}
thermo          ${{n_check}}
# checkpoint requests (dem_reference.liggghts.checkpoint): this file is included after every chunk
shell           mkdir {CHECKPOINT_DIR}
print           "# no checkpoint requested" file {REQUEST} screen no
"""


def _dump_cadence(dg: DeckGeometry, when: str | None) -> str:
    """The dumps every ``n_h / per`` steps in the fine chunks (``when``: the condition on ``k``,
    None: the rest after the last chunk, decided here), every ``n_h`` elsewhere; nothing without
    fine rows (such a deck is the one written before they existed)."""
    chunks = dg.fine_chunks()
    if chunks is None:
        return ""
    fine = " ".join(f'"dump_modify {d} every ${{n_hf}}"' for d in DUMPS)
    coarse = " ".join(f'"dump_modify {d} every ${{n_h}}"' for d in DUMPS)
    if when is None:
        rest = dg.turning_plan()[2] // dg.options.check_every + 1
        every = "${n_hf}" if chunks[0] <= rest <= chunks[1] else "${n_h}"
        return "".join(f"dump_modify     {d} every {every}\n" for d in DUMPS)
    return f'if "{when}" then {fine} else {coarse}\n'


def deck_script(dg: DeckGeometry) -> str:
    """The input script: its sections in order."""
    c = deck_context(dg)
    L = [_deck_header(c), _deck_setup(c), _deck_settle(c), _deck_friction_switch(c), _deck_turning(c)]
    chunks = dg.fine_chunks()
    if chunks:
        L.append(f"variable        n_hf equal ${{n_h}}/{c.protocol.history_fine[2]}   "
                 f"# steps per fine history row (history_fine, chunks {chunks[0]} to {chunks[1]})\n")
    if c.n_chunks:
        cadence = _dump_cadence(dg, f"${{k}} >= {chunks[0]} && ${{k}} <= {chunks[1]}") if chunks else ""
        L.append(f"""variable        k_first equal ${{resume_k}}+1
if "${{k_first}} > {c.n_chunks}" then "jump SELF turned"
variable        k loop ${{k_first}} {c.n_chunks}
label           turning
{cadence}run             ${{n_check}}
if "${{keatom}} > {c.ke_bound:.6g}" then "print 'DEM_ERROR unstable (rotation): kinetic energy per particle ${{keatom}} > bound {c.ke_bound:.6g} m g 2a at theta ${{theta}}'" "quit"
print           "DEM_PROGRESS theta=${{theta}} step=$(step) unbalanced=${{unbal}}"
include         {REQUEST}
next            k
jump            SELF turning
label           turned
""")
    if c.rest:
        L.append(f"variable        n_rest equal {c.rest}*${{n_h}}\n{_dump_cadence(dg, None)}run             ${{n_rest}}\n")
    if c.n_int == 0:
        L.append("run             0\n")
    L.append('print           "DEM_DONE theta=${theta} step=$(step)"\n')
    return "".join(L)


def input_texts(scene: Scene, protocol: Protocol | None = None, options: LiggghtsOptions | None = None) -> dict:
    """The text of every input file, the deck first."""
    protocol = protocol or Protocol()
    options = options or LiggghtsOptions()
    check(scene, protocol, options)
    dg = DeckGeometry(Geometry(scene, protocol), options)  # one geometry: one model solve
    return {DECK: deck_script(dg), DATA: data_text(dg),
            MESH["xi"]: stl_text(dg, "xi"), MESH["eta"]: stl_text(dg, "eta")}
