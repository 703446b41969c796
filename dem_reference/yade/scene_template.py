# -*- coding: utf-8 -*-
__HEADER__
import hashlib
import json
import math
import os
import re
import shutil
import signal
import sys
import time
import uuid

import numpy as np
from yade import O, utils, Vector3, Quaternion
from yade.wrapper import (
    Bo1_Box_Aabb, Bo1_Sphere_Aabb, ForceResetter, FrictMat, Ig2_Box_Sphere_ScGeom,
    Ig2_Sphere_Sphere_ScGeom, InsertionSortCollider, InteractionLoop,
    Ip2_FrictMat_FrictMat_FrictPhys, Law2_ScGeom_FrictPhys_CundallStrack, MatchMaker,
    NewtonIntegrator, RotationEngine,
)

# Every number of the experiment (DEM units). A yade-batch table or key=value arguments
# override entries by name (see "Script arguments" below).
P = __PARAMS__

# Starting displacements (DEM lengths, per site in lattice order, x then y), or None to start
# from the undeformed lattice. When given, they are the linear model's frictionless
# equilibrium with elastic walls as stiff as these: only the soft, slowly settling modes of
# the normal-spring lattice are skipped; the DEM still settles to its own equilibrium.
START = __START__

# Script arguments as key=value (the stock launcher eats --options): out=DIR, and any key of P
# (numbers); yade-batch tables are read through readParamsFromTable when present.
# resume=1 continues from the last checkpoint in DIR/checkpoint (see "Checkpoints" below).
# settled=SDIR: the settled state (see "Shared settling" below), loaded from SDIR when it is
# there, else settled here and saved there; settle_only=1 stops once it is saved.
OUT = "dem_out"
RESUME = False
SETTLED = None
SETTLE_ONLY = False
for _arg in sys.argv[1:]:
    _k, _, _v = _arg.partition("=")
    if _k == "out":
        OUT = _v
    elif _k == "resume":
        RESUME = _v not in ("", "0", "false", "no")
    elif _k == "settled":
        SETTLED = _v or None
    elif _k == "settle_only":
        SETTLE_ONLY = _v not in ("", "0", "false", "no")
    elif _k in P:
        try:
            P[_k] = json.loads(_v)   # numbers, true/false, null, [lists]
        except ValueError:
            P[_k] = _v
if os.environ.get("YADE_BATCH"):  # yade-batch sets it to TABLE:LINE; the columns are keys of P
    from yade import utils as _u

    _u.readParamsFromTable(noTableOk=True, **{k: v for k, v in P.items() if not isinstance(v, (list, dict))})
    from yade.params import table as _table

    P.update({k: getattr(_table, k) for k in P if hasattr(_table, k)})
FRAMES = os.path.join(OUT, "frames")
os.makedirs(FRAMES, exist_ok=True)


def log(msg):
    print(msg, flush=True)


# --- units and geometry ------------------------------------------------------------------
L = P["L"]
D = P["diameter"]          # 2a
a = 0.5 * D
m, g, kn = P["m"], P["g"], P["kn"]
mu, kt = P["mu"], P["kt"]
kw = P["kw"]               # wall stiffness in units of kn
a0 = math.radians(P["alpha0"])
phig = math.radians(P["phig"])
c0, s0 = math.cos(a0), math.sin(a0)
XI, ETA = np.array([1.0, 0.0]), np.array([c0, s0])
XI_PERP, ETA_PERP = np.array([0.0, 1.0]), np.array([s0, -c0])   # inward wall normals
GRAV = -g * np.array([math.cos(a0 / 2 + phig), math.sin(a0 / 2 + phig)])
RAD_PER_THETA = m * g / (D * kn)   # the model's theta = 2a kn (alpha - alpha0) / (m g)
# Pivot: the foot of particle (0,0) on the turning wall (the model's v'_i = -theta i).
PIVOT = {"xi": -a * XI_PERP, "eta": -a * ETA_PERP}[P["rotating"]]
SPIN = -1.0 if P["rotating"] == "xi" else 1.0   # the V opens: xi-wall clockwise, eta-wall ccw

# --- materials: friction off while settling (the model's frictionless T = 0 start) ---------
disk_mat = O.materials.append(FrictMat(young=1.0, poisson=kt, frictionAngle=0.0,
                                       density=m / (4.0 / 3.0 * math.pi * a ** 3), label="disk"))
wall_mat = O.materials.append(FrictMat(young=1.0, poisson=kt, frictionAngle=0.0, density=1.0,
                                       label="wall"))

# --- walls: ids 0 (xi-wall, tangent to row j = 0) and 1 (eta-wall, tangent to column i = 0) ---
HALF_LEN = (0.5 * L + 1.5) * D   # along the wall, from -1.5 D past the pivot to beyond the far end
THICK = 0.5 * D
MID = (0.5 * L) * D


def wall_box(foot, along, inward, angle):
    center = foot + MID * along - THICK * inward
    return utils.box(center=(center[0], center[1], 0.0), extents=(HALF_LEN, THICK, D),
                     orientation=Quaternion((0, 0, 1), angle), fixed=True, material=wall_mat,
                     mask=0b111)


XI_WALL = O.bodies.append(wall_box(-a * XI_PERP, XI, XI_PERP, 0.0))
ETA_WALL = O.bodies.append(wall_box(-a * ETA_PERP, ETA, ETA_PERP, a0))
TURNING = XI_WALL if P["rotating"] == "xi" else ETA_WALL
WALLS = (XI_WALL, ETA_WALL)

# --- disks on the rhombic lattice, numbered as linmodel.lattice (j outer, i inner) ---------
SITES = [(i, j) for j in range(L) for i in range(L - j)]
INERTIA = 0.5 * m * a ** 2
for k, (i, j) in enumerate(SITES):
    x = D * (i * XI + j * ETA)
    # Row parity masks + avoidSelfInteractionMask keep only the model's contacts: the
    # diagonal (i+1,j)-(i,j+1) pairs have equal parity, lattice neighbours opposite.
    mask = 0b011 if (P["include_diagonal"] or (i + j) % 2 == 0) else 0b101
    b = utils.sphere((x[0], x[1], 0.0), a, material=disk_mat, mask=mask)
    b.state.refPos = Vector3(x[0], x[1], 0.0)   # displacements are measured from the lattice site
    if START is not None:
        b.state.pos = Vector3(x[0] + START[2 * k], x[1] + START[2 * k + 1], 0.0)
    # fixed walls: a wall particle's centre moves with the wall point it touches (its
    # velocity is prescribed below), its rotation stays free
    b.state.blockedDOFs = "xyzXY" if (P["walls"] == "fixed" and (i == 0 or j == 0)) else "zXY"
    b.state.mass = m
    b.state.inertia = Vector3(INERTIA, INERTIA, INERTIA)
    O.bodies.append(b)
N_DISKS = len(SITES)
FIRST_DISK = 2   # body id of lattice index 0
# fixed walls: the particles on the turning wall, and how far along the wall each one sits
TURNING_ROW = [(FIRST_DISK + k, (i if P["rotating"] == "xi" else j) * D) for k, (i, j) in enumerate(SITES)
               if P["walls"] == "fixed" and (j == 0 if P["rotating"] == "xi" else i == 0)]


# --- engines ------------------------------------------------------------------------------
def pair_values(disk_disk, disk_wall):
    return MatchMaker(matches=((disk_mat, disk_mat, disk_disk), (disk_mat, wall_mat, disk_wall),
                               (wall_mat, disk_mat, disk_wall)), algo="val", val=disk_disk)


O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()],
                          avoidSelfInteractionMask=0 if P["include_diagonal"] else 0b110),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
        # kn, ks set exactly (the default rules derive them from young and radii)
        [Ip2_FrictMat_FrictMat_FrictPhys(kn=pair_values(kn, kw * kn),
                                         ks=pair_values(kt * kn, kt * kn))],
        [Law2_ScGeom_FrictPhys_CundallStrack()],
    ),
    RotationEngine(ids=[TURNING], rotationAxis=(0, 0, 1), angularVelocity=0.0,
                   rotateAroundZero=True, zeroPoint=(PIVOT[0], PIVOT[1], 0.0), dead=True,
                   label="turn"),
    NewtonIntegrator(gravity=(GRAV[0], GRAV[1], 0.0), damping=P["settle_damping"], label="newton"),
]
# Time steps from dem_reference (a Gershgorin bound of the largest eigenfrequency, lowered for
# Cundall's local damping, which raises the effective stiffness by 1 + damping).
O.dt = P["dt_settle"]
T0 = math.sqrt(m / kn)
WALL_ORI0 = O.bodies[TURNING].state.rot()[2]   # the box's own orientation at the start


# --- raw frames: dem_reference.yade turns them into the shared result ----------------------
def raw_frame(theta, alpha, rate, index, held=0):
    """Bodies and interactions as plain arrays, in lattice order (one file per history angle)."""
    st = [O.bodies[FIRST_DISK + k].state for k in range(N_DISKS)]
    pos = np.array([[s.pos[0], s.pos[1]] for s in st])
    vel = np.array([[s.vel[0], s.vel[1]] for s in st])
    omega = np.array([s.angVel[2] for s in st])
    rot = np.array([s.rot()[2] for s in st])
    pairs, f_pair, wall, wall_disk, f_wall, wall_overlap = [], [], [], [], [], []
    for I in O.interactions:
        if not I.isReal:
            continue
        f = I.phys.normalForce + I.phys.shearForce   # on id2
        if I.id1 in WALLS or I.id2 in WALLS:
            w, d, s = (I.id1, I.id2, 1.0) if I.id1 in WALLS else (I.id2, I.id1, -1.0)
            wall.append(0 if w == XI_WALL else 1)
            wall_disk.append(d - FIRST_DISK)
            f_wall.append((s * f[0], s * f[1]))
            wall_overlap.append(I.geom.penetrationDepth)
        else:
            pairs.append((I.id1 - FIRST_DISK, I.id2 - FIRST_DISK))
            f_pair.append((f[0], f[1]))
    path = os.path.join(FRAMES, "frame_%05d.npz" % index)
    with open(path + ".part", "wb") as fh:
        np.savez(fh, theta=theta, alpha=alpha, iteration=O.iter, time=O.time, rate=rate, pos=pos, vel=vel,
                 omega=omega, rot=rot, pairs=np.array(pairs, dtype=np.int64).reshape(-1, 2),
                 f_pair=np.array(f_pair).reshape(-1, 2), wall=np.array(wall, dtype=np.int64),
                 wall_disk=np.array(wall_disk, dtype=np.int64), f_wall=np.array(f_wall).reshape(-1, 2),
                 wall_overlap=np.array(wall_overlap), held=held, unbalanced_engine=unbalanced(),
                 kinetic_engine=utils.kineticEnergy())
    os.replace(path + ".part", path)


VTK = None


def native_vtk(index):
    """YADE's own VTK output of the current state (yade.export.VTKExporter: the disks with
    their displacement and velocity, the interactions with their forces), when asked for."""
    global VTK
    if VTK is None:
        from yade import export

        os.makedirs(os.path.join(OUT, "vtk"), exist_ok=True)
        VTK = export.VTKExporter(os.path.join(OUT, "vtk", "yade"))
    disks = list(range(FIRST_DISK, FIRST_DISK + N_DISKS))
    VTK.exportSpheres(ids=disks, what=dict(displacement="b.state.displ()", velocity="b.state.vel",
                                           rotation="b.state.rot()"), numLabel=index)
    VTK.exportInteractions(ids=[(I.id1, I.id2) for I in O.interactions if I.isReal],
                           what=dict(normal_force="i.phys.normalForce", shear_force="i.phys.shearForce"),
                           numLabel=index)


def coulomb_state():
    """(largest |F_t| / (mu F_n), contacts within near_limit of the limit but not at it) over
    disk contacts: the rate control's view of the state (contacts at the limit are sliding)."""
    worst, near = 0.0, 0
    lo, at = 1.0 - P["near_limit"], 1.0 - 1e-5
    for I in O.interactions:
        if I.id1 in HELD and I.id2 in HELD:
            continue  # a fixed wall's own contact: the wall prescribes it, no Coulomb check
        if I.isReal and I.id1 not in WALLS and I.id2 not in WALLS and mu > 0:
            fn = I.phys.normalForce.norm()
            if fn > 0:
                r = I.phys.shearForce.norm() / (mu * fn)
                worst = max(worst, r)
                if lo <= r < at:
                    near += 1
    return worst, near


FREE = [FIRST_DISK + k for k, (i, j) in enumerate(SITES) if not (P["walls"] == "fixed" and (i == 0 or j == 0))]
HELD = set(range(FIRST_DISK, FIRST_DISK + N_DISKS)) - set(FREE)   # moved by a fixed wall


def unbalanced():
    """YADE's unbalanced force; with fixed walls over the free disks only (the wall holds its own
    particles: their net force is the wall's reaction, not an imbalance)."""
    if P["walls"] != "fixed":
        return utils.unbalancedForce()
    net = {b: Vector3(GRAV[0] * m, GRAV[1] * m, 0.0) for b in FREE}
    total, count = 0.0, 0
    for I in O.interactions:
        if not I.isReal:
            continue
        f = I.phys.normalForce + I.phys.shearForce   # on id2
        total += f.norm()
        count += 1
        if I.id2 in net:
            net[I.id2] += f
        if I.id1 in net:
            net[I.id1] -= f
    mean_f = total / count if count else 0.0
    return sum(v.norm() for v in net.values()) / len(net) / mean_f if mean_f > 0 else float("inf")


def check_bounds(where, theta=float("nan")):
    ub, ke = unbalanced(), utils.kineticEnergy()
    if not (math.isfinite(ub) and math.isfinite(ke)):
        raise RuntimeError("DEM unstable (%s): unbalanced force or kinetic energy is not finite" % where)
    if ke / N_DISKS > P["max_kinetic"] * m * g * D:
        raise RuntimeError("DEM unstable (%s): kinetic energy per particle %.3g > bound %.3g m g 2a "
                           "(time step too large?)" % (where, ke / N_DISKS, P["max_kinetic"]))
    if where == "rotation" and ub > P["max_unbalanced"]:
        raise RuntimeError("DEM unstable (rotation): unbalanced force %.3g > bound %.3g at theta %.4f"
                           % (ub, P["max_unbalanced"], theta))
    return ub


# --- checkpoints ----------------------------------------------------------------------------
# A checkpoint is O.save of the whole simulation (binary: every double exactly) and the
# turning loop's own state, written between two frames, in DIR/checkpoint: sim-NNNNNN.yade,
# then state-NNNNNN.json (written last: it commits the checkpoint and holds the size and hash
# of its sim file). One is written when DIR/checkpoint/request appears (its text "stop": then
# stop) or after SIGTERM (then stop); the frames written so far stay in DIR/frames. Stopped
# runs exit with STOPPED_EXIT. resume=1 loads the last committed one and goes on as if the
# run had never stopped.
CKPT = os.path.join(OUT, "checkpoint")
REQUEST = os.path.join(CKPT, "request")
CHECKPOINT_FORMAT = __CHECKPOINT_FORMAT__
STOPPED_EXIT = 75
STOP = []
signal.signal(signal.SIGTERM, lambda signum, frame: STOP.append(signum))


def committed_checkpoints():
    """[(number, state file)] of the committed checkpoints, oldest first."""
    if not os.path.isdir(CKPT):
        return []
    return sorted((int(f[6:12]), os.path.join(CKPT, f)) for f in os.listdir(CKPT)
                  if re.match(r"state-\d{6}\.json$", f))


def file_sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_checkpoint(state):
    os.makedirs(CKPT, exist_ok=True)
    have = committed_checkpoints()
    seq = have[-1][0] + 1 if have else 1
    sim = os.path.join(CKPT, "sim-%06d.yade" % seq)
    O.save(sim)
    with open(sim, "rb+") as fh:
        os.fsync(fh.fileno())
    state = dict(state, format=CHECKPOINT_FORMAT, seq=seq, sim=os.path.basename(sim),
                 size=os.path.getsize(sim), sha256=file_sha256(sim))
    path = os.path.join(CKPT, "state-%06d.json" % seq)
    with open(path + ".part", "w") as fh:
        json.dump(state, fh, indent=1, sort_keys=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(path + ".part", path)
    for _, old in have:  # superseded
        with open(old) as fh:
            old_sim = json.load(fh).get("sim")
        os.unlink(old)
        if old_sim and os.path.exists(os.path.join(CKPT, old_sim)):
            os.unlink(os.path.join(CKPT, old_sim))
    log("CHECKPOINT theta=%.6f seq=%d frames=%d" % (state["theta"], seq, state["n_frames"]))


def checkpoint_requested():
    """(asked, stop): a request file (taken away) or SIGTERM."""
    asked, stop = bool(STOP), bool(STOP)
    if os.path.exists(REQUEST):
        try:
            with open(REQUEST) as fh:
                stop = stop or fh.read().strip() == "stop"
            os.unlink(REQUEST)
        except OSError:
            pass
        asked = True
    return asked, stop


def load_checkpoint():
    have = committed_checkpoints()
    if not have:
        raise RuntimeError("resume=1 but no committed checkpoint in %s" % CKPT)
    with open(have[-1][1]) as fh:
        state = json.load(fh)
    sim = os.path.join(CKPT, state["sim"])
    if state.get("format") != CHECKPOINT_FORMAT or file_sha256(sim) != state["sha256"]:
        raise RuntimeError("checkpoint %s is damaged or of another format" % have[-1][1])
    O.load(sim)
    return state


# --- 1. settle frictionless ---------------------------------------------------------------
def settle():
    """Frictionless until the unbalanced force is below settle_tol; (iterations, seconds, ub)."""
    max_settle = int(P["settle_max_t0"] * T0 / P["dt_settle"])
    last_print = time.time()
    while True:
        for _ in range(200):
            O.step()
        ub = check_bounds("settling")
        if STOP:
            log("STOPPED while settling (no checkpoint before the wall turns)")
            sys.exit(STOPPED_EXIT)
        if time.time() - last_print > 5.0:
            log("PROGRESS settling it=%d unbalanced=%.3g it/s=%.0f" % (O.iter, ub, O.iter / (time.time() - t_start)))
            last_print = time.time()
        if ub < P["settle_tol"]:
            break
        if O.iter > max_settle:
            raise RuntimeError("settling did not reach unbalancedForce < %g in %d iterations (now %.3g): "
                               "time step too large or damping too small?" % (P["settle_tol"], O.iter, ub))
    log("SETTLED it=%d unbalanced=%.3g seconds=%.1f" % (O.iter, ub, time.time() - t_start))
    # fail fast if the masks let the wrong contacts through (dem_reference checks which ones)
    n_real = sum(1 for I in O.interactions if I.isReal)
    if n_real != L * (L - 1) + 2 * L and not P["include_diagonal"] and P["walls"] == "sliding":
        raise RuntimeError("settled state has %d interactions, expected L(L-1) + 2L = %d" % (n_real, L * (L - 1) + 2 * L))
    return O.iter, time.time() - t_start, ub


# --- shared settling -------------------------------------------------------------------------
# The frictionless settling depends on nothing of how the wall turns (its rate, the dampings
# after it, the history): runs that differ only there reach the same settled state, bit for bit.
# Saved right after settle() (O.save keeps every double exactly, as the checkpoints do), it is
# loaded by the others instead of settling again: SDIR/settled.yade, the run's frame 0, then
# SDIR/settled.json (its iterations, seconds, size and hash), written into SDIR.part-PID and
# renamed to SDIR last.
FRAME0 = "frame_00000.npz"


def begin_settled(sdir):
    """O.save of the settled state (before friction) into sdir.part-PID; the folder."""
    part = "%s.part-%d" % (sdir, os.getpid())
    os.makedirs(part, exist_ok=True)
    sim = os.path.join(part, "settled.yade")
    O.save(sim)
    with open(sim, "rb+") as fh:
        os.fsync(fh.fileno())
    return part


def finish_settled(part, sdir, frame0, iterations, seconds):
    """Frame 0 beside the saved state, then settled.json (its size and hash), then the rename."""
    shutil.copyfile(frame0, os.path.join(part, FRAME0))
    sim = os.path.join(part, "settled.yade")
    with open(os.path.join(part, "settled.json"), "w") as fh:
        json.dump(dict(format=CHECKPOINT_FORMAT, iterations=iterations, seconds=seconds, size=os.path.getsize(sim),
                       sha256=file_sha256(sim)), fh, indent=1, sort_keys=True)
        fh.flush()
        os.fsync(fh.fileno())
    try:
        os.rename(part, sdir)
    except OSError:  # another run saved it first: the same bits
        shutil.rmtree(part, ignore_errors=True)
    log("SETTLED-SAVED %s" % sdir)


def load_settled(sdir):
    """(iterations, seconds) of the settled state in sdir, now loaded; None if sdir has none."""
    meta = os.path.join(sdir, "settled.json")
    if not os.path.exists(meta):
        return None
    with open(meta) as fh:
        st = json.load(fh)
    sim = os.path.join(sdir, "settled.yade")
    if st.get("format") != CHECKPOINT_FORMAT or file_sha256(sim) != st["sha256"]:
        raise RuntimeError("settled state %s is damaged or of another format" % sdir)
    O.load(sim)
    log("SETTLED it=%d (loaded from %s, settled in %.1f s)" % (O.iter, sdir, st["seconds"]))
    return st["iterations"], st["seconds"]


# --- 2. friction on, every shear force zero (the model's T = 0 at theta = 0) ---------------
def friction_on():
    for I in O.interactions:
        if I.isReal and I.id1 not in WALLS and I.id2 not in WALLS:
            I.phys.tangensOfFrictionAngle = mu
            I.phys.shearForce = Vector3(0, 0, 0)
    O.materials[disk_mat].frictionAngle = math.atan(mu)   # contacts made later (walls stay at 0)
    O.engines[-1].damping = P["damping_elastic"]
    O.dt = P["dt_turn"]


theta_end = P["theta_end"]
events = sorted(set(P["history_thetas"]
                    + [t for t in P["snapshots"] if t > 0] + [theta_end]))
events = [t for t in events if 0 < t <= theta_end + 1e-12]
# the rate control reads the unbalanced force only when a rate depends on it
NEED_UB = P["event_unbalanced"] is not None
t_start = time.time()
log("SCENE L=%d n=%d dt=%.4g / %.4g (settle / turn, %.4g / %.4g sqrt(m/kn)) kw=%g kn"
    % (L, N_DISKS, P["dt_settle"], P["dt_turn"], P["dt_settle"] / T0, P["dt_turn"] / T0, kw))
if RESUME:
    ST = load_checkpoint()
    t_start = time.time() - ST["elapsed"]
    t_rot = time.time() - ST["rotation_elapsed"]
    RUN_ID, settle_iter, settle_seconds = ST["run_id"], ST["settle_iterations"], ST["settle_seconds"]
    settle_loaded, settled_from = ST.get("settle_loaded", False), ST.get("settled_from")
    event0, n_frames, it_rot0, alpha = ST["event"], ST["n_frames"], ST["it_rot0"], ST["alpha"]
    ratio, near, w, ub_rate = ST["ratio"], ST["near"], ST["w"], ST["ub_rate"]
    iterations, theta_sliding_damping = ST["iterations"], ST["theta_sliding_damping"]
    resumed = ST["resumed"] + [ST["theta"]]
    log("RESUMED theta=%.6f it=%d frames=%d" % (ST["theta"], O.iter, n_frames))
else:
    RUN_ID = uuid.uuid4().hex
    loaded = load_settled(SETTLED) if SETTLED else None
    settle_loaded = loaded is not None
    settled_from = os.path.basename(SETTLED) if settle_loaded else None
    if settle_loaded:
        settle_iter, settle_seconds = loaded
    else:
        settle_iter, settle_seconds, _ = settle()
        part = begin_settled(SETTLED) if SETTLED else None
    friction_on()
    n_frames = 0
    frame0 = os.path.join(FRAMES, "frame_%05d.npz" % n_frames)
    if settle_loaded:
        # written by the run that settled: a loaded state lacks what only a step computes (the
        # wall overlaps), and frame 0 reads nothing of the turning
        shutil.copyfile(os.path.join(SETTLED, FRAME0), frame0)
    else:
        raw_frame(0.0, 0.0, 0.0, n_frames)
        if part:
            finish_settled(part, SETTLED, frame0, settle_iter, settle_seconds)
    n_frames += 1
    if SETTLE_ONLY:
        log("DONE settling only (the wall does not turn)")
        sys.exit(0)
    if P["vtk_every"]:
        native_vtk(0)
    event0, it_rot0, alpha, t_rot = 0, O.iter, 0.0, time.time()
    # a loaded state has no forces until its first step: frame 0 holds the settled one's
    ub0 = float(np.load(frame0)["unbalanced_engine"]) if settle_loaded else (unbalanced() if NEED_UB else 0.0)
    ratio, near, ub_rate = 0.0, 0, (ub0 if NEED_UB else 0.0)
    w = None
    iterations = {"elastic": 0, "slow": 0, "fast": 0}   # at each kind of rate (the rest: held)
    theta_sliding_damping = None
    resumed = []

# --- 3. turn the wall, one frame at every history angle --------------------------------------
turn = O.engines[3]
turn.dead = False
last_print = time.time()


def rate_now(ratio, near, ub):
    """The wall rate for the state: rate_elastic until a contact nears its limit; past it the
    slow rate while a slip event is near (a contact within near_limit of its limit, or the
    unbalanced force above event_unbalanced), rate_fast between events."""
    if ratio < P["elastic_ratio"]:
        return P["rate_elastic"] if P["rate_elastic"] is not None else P["rate"]
    if P["rate_fast"] is None:
        return P["rate"]
    if near > 0 or (P["event_unbalanced"] is not None and ub > P["event_unbalanced"]):
        return P["rate"]
    return P["rate_fast"]


def move_wall_particles(omega):
    """Fixed walls: each particle on the turning wall moves with its foot point on the wall,
    at omega x (foot - pivot), normal to the wall (the model's v'_i = -theta i)."""
    tw = {"xi": XI, "eta": ETA}[P["rotating"]]
    r = np.array([[math.cos(SPIN * alpha), -math.sin(SPIN * alpha)], [math.sin(SPIN * alpha), math.cos(SPIN * alpha)]]) @ tw
    for bid, s in TURNING_ROW:
        O.bodies[bid].state.vel = Vector3(-omega * s * r[1], omega * s * r[0], 0.0)


def relax(limit, max_iterations, theta):
    """Hold the wall until the unbalanced force is below limit (at most max_iterations); the
    decay is logged at doubling hold lengths."""
    turn.angularVelocity = 0.0
    move_wall_particles(0.0)
    held, ub0, trace, next_log = 0, unbalanced(), [], 100
    while held < max_iterations:
        for _ in range(100):
            O.step()
        held += 100
        ub = unbalanced()
        if held >= next_log:
            trace.append("%d:%.3g" % (held, ub))
            next_log *= 2
        if ub < limit:
            break
    log("RELAX theta=%.4f held=%d unbalanced=%.3g->%.3g trace=%s" % (theta, held, ub0, ub, ",".join(trace)))
    return held


def sliding_damping(ratio):
    """From the first contact at elastic_ratio of its limit on, the sliding phase's damping
    (once switched, it stays)."""
    global theta_sliding_damping
    newton = O.engines[-1]
    if ratio >= P["elastic_ratio"] and theta_sliding_damping is None:
        newton.damping = P["damping"]
        theta_sliding_damping = alpha / RAD_PER_THETA
        log("DAMPING theta=%.4f max_ratio=%.3f damping=%g" % (alpha / RAD_PER_THETA, ratio, P["damping"]))


def loop_state(next_event):
    """Everything the turning loop carries from one frame to the next (with O.save: a checkpoint)."""
    return dict(theta=alpha / RAD_PER_THETA, event=next_event, alpha=alpha, ratio=ratio, near=near, w=w,
                ub_rate=ub_rate, iterations=iterations, theta_sliding_damping=theta_sliding_damping,
                n_frames=n_frames, it_rot0=it_rot0, run_id=RUN_ID, settle_iterations=settle_iter,
                settle_seconds=settle_seconds, settle_loaded=settle_loaded, settled_from=settled_from,
                elapsed=time.time() - t_start,
                rotation_elapsed=time.time() - t_rot, iteration=O.iter, resumed=resumed)


EVERY = P["control_every"]
# the state costs a pass over every interaction in Python: read it every chunk only when a rate
# depends on it, else once per frame
WATCH = P["rate_fast"] is not None or (P["rate_elastic"] is not None and P["rate_elastic"] != P["rate"])
snap_set = set(round(t, 9) for t in P["snapshots"])
held_since_frame = 0
if w is None:
    w = rate_now(ratio, near, ub_rate)
for k_event in range(event0, len(events)):
    theta_t = events[k_event]
    alpha_t = theta_t * RAD_PER_THETA
    while alpha < alpha_t * (1 - 1e-13):
        w = rate_now(ratio, near, ub_rate)
        # Land on the event in whole steps at one rate a little below w: a short last step would
        # drop the wall's speed once per row, and the onset would then move with the history's
        # spacing (1.22 points of Fig. 4's onset between rows every 0.02 and every 0.002,
        # docs/dem_protocol.md "How YADE's wall lands on a history row").
        need = max(1, int(math.ceil((alpha_t - alpha) / (w * O.dt) - 1e-9)))
        w_land = (alpha_t - alpha) / (need * O.dt)
        n = min(need, EVERY)
        turn.angularVelocity = SPIN * w_land
        move_wall_particles(SPIN * w_land)
        for _ in range(n):
            O.step()
        alpha = alpha_t if n == need else alpha + n * w_land * O.dt
        phase = "elastic" if ratio < P["elastic_ratio"] else ("fast" if w == P["rate_fast"] else "slow")
        iterations[phase] += n
        if NEED_UB:
            ub_rate = unbalanced()
        if WATCH:
            ratio, near = coulomb_state()
            sliding_damping(ratio)
        if time.time() - last_print > 5.0:
            ips = (O.iter - it_rot0) / max(time.time() - t_rot, 1e-9)
            log("PROGRESS theta=%.3f it=%d it/s=%.0f unbalanced=%.3g max_ratio=%.3f near=%d rate=%.3g"
                % (alpha / RAD_PER_THETA, O.iter, ips, unbalanced(), ratio, near, w))
            last_print = time.time()
    if P["relax_unbalanced"] is not None and round(theta_t, 9) in snap_set:
        held_since_frame += relax(P["relax_unbalanced"], P["relax_max_iterations"], theta_t)
        if NEED_UB:
            ub_rate = unbalanced()
    check_bounds("rotation", theta_t)
    if not WATCH:
        ratio, near = coulomb_state()   # once per frame: for the progress line and the phase count
        sliding_damping(ratio)
    raw_frame(theta_t, alpha, w, n_frames, held_since_frame)
    held_since_frame = 0
    n_frames += 1
    if P["vtk_every"] and (n_frames - 1) % P["vtk_every"] == 0:
        native_vtk(n_frames - 1)
    asked, stop = checkpoint_requested()
    if asked and k_event + 1 < len(events):
        write_checkpoint(loop_state(k_event + 1))
        if stop:
            log("STOPPED theta=%.6f (resume=1 goes on from here)" % (alpha / RAD_PER_THETA))
            sys.exit(STOPPED_EXIT)
turn.dead = True
move_wall_particles(0.0)
O.bodies[TURNING].state.vel = Vector3(0, 0, 0)
O.bodies[TURNING].state.angVel = Vector3(0, 0, 0)

import yade.config
meta = dict(
    status="frames", run_id=RUN_ID, params=P, dt_settle=P["dt_settle"], dt=P["dt_turn"],
    dt_over_t0=P["dt_turn"] / T0, settle_iterations=settle_iter, settle_seconds=settle_seconds,
    settle_loaded=settle_loaded, settled_from=settled_from,
    rotation_iterations=O.iter - it_rot0, rotation_seconds=time.time() - t_rot,
    iterations_elastic_rate=iterations["elastic"], iterations_slow_rate=iterations["slow"],
    iterations_fast_rate=iterations["fast"], iterations_held=O.iter - it_rot0 - sum(iterations.values()),
    total_seconds=time.time() - t_start, frames=n_frames, theta_sliding_damping=theta_sliding_damping, theta_tracked=alpha / RAD_PER_THETA,
    theta_from_wall_orientation=SPIN * (O.bodies[TURNING].state.rot()[2] - WALL_ORI0) / RAD_PER_THETA,
    yade_version=yade.config.version, resumed_from_theta=resumed,
)
with open(os.path.join(OUT, "engine.json.part"), "w") as fh:
    json.dump(meta, fh, indent=1, sort_keys=True)
os.replace(os.path.join(OUT, "engine.json.part"), os.path.join(OUT, "engine.json"))
log("DONE theta=%.4f (wall orientation %.4f) seconds=%.1f" % (meta["theta_tracked"], meta["theta_from_wall_orientation"], meta["total_seconds"]))
