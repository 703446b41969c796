# -*- coding: utf-8 -*-
__HEADER__
import json
import math
import os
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

P = __PARAMS__

# Starting displacements (DEM lengths, per site in lattice order, x then y), or None to start
# from the undeformed lattice. When given, they are the linear model's frictionless
# equilibrium with elastic walls as stiff as these: only the soft, slowly settling modes of
# the normal-spring lattice are skipped; the DEM still settles to its own equilibrium.
START = __START__

# Script arguments as key=value (the stock launcher eats --options): out=DIR
OUT = "dem_out"
for _arg in sys.argv[1:]:
    if _arg.startswith("out="):
        OUT = _arg[4:]
os.makedirs(OUT, exist_ok=True)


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
# The model's theta = 2a kn (alpha - alpha0) / (m g)
RAD_PER_THETA = m * g / (D * kn)
# Pivots: the foot of particle (0,0) on the turning wall (the model's v'_i = -theta i).
PIVOT = {"xi": -a * XI_PERP, "eta": -a * ETA_PERP}[P["rotating"]]
SPIN = -1.0 if P["rotating"] == "xi" else 1.0   # the V opens: xi-wall clockwise, eta-wall ccw
N_WALL = {"xi": XI_PERP, "eta": ETA_PERP}[P["rotating"]]
T_WALL = {"xi": XI, "eta": ETA}[P["rotating"]]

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

# --- disks on the rhombic lattice, numbered as linmodel.lattice (j outer, i inner) ---------
SITES = [(i, j) for j in range(L) for i in range(L - j)]
ID_OF = {}
INERTIA = 0.5 * m * a ** 2
for (i, j) in SITES:
    x = D * (i * XI + j * ETA)
    # Row parity masks + avoidSelfInteractionMask keep only the model's contacts: the
    # diagonal (i+1,j)-(i,j+1) pairs have equal parity, lattice neighbours opposite.
    mask = 0b011 if (P["include_diagonal"] or (i + j) % 2 == 0) else 0b101
    b = utils.sphere((x[0], x[1], 0.0), a, material=disk_mat, mask=mask)
    b.state.refPos = Vector3(x[0], x[1], 0.0)   # displacements are measured from the lattice site
    if START is not None:
        # start near equilibrium (see START below); settling still has to reach the tolerance
        k = len(ID_OF)
        b.state.pos = Vector3(x[0] + START[2 * k], x[1] + START[2 * k + 1], 0.0)
    b.state.blockedDOFs = "zXY"
    b.state.mass = m
    b.state.inertia = Vector3(INERTIA, INERTIA, INERTIA)
    ID_OF[(i, j)] = O.bodies.append(b)
DISK_IDS = np.array([ID_OF[s] for s in SITES])
SITE_I = np.array([s[0] for s in SITES])
SITE_J = np.array([s[1] for s in SITES])
IJ_OF_ID = {ID_OF[s]: s for s in SITES}
N_DISKS = len(SITES)

KIND = {"xi": 0, "eta": 1, "diag": 2, "xi-wall": 3, "eta-wall": 4, "other": 5}


def classify(id1, id2):
    """Contact kind and the model's label (lower site, or the wall particle)."""
    if id1 in (XI_WALL, ETA_WALL) or id2 in (XI_WALL, ETA_WALL):
        w, b = (id1, id2) if id1 in (XI_WALL, ETA_WALL) else (id2, id1)
        return KIND["xi-wall" if w == XI_WALL else "eta-wall"], IJ_OF_ID[b]
    (i1, j1), (i2, j2) = IJ_OF_ID[id1], IJ_OF_ID[id2]
    di, dj = i2 - i1, j2 - j1
    if dj == 0 and abs(di) == 1:
        return KIND["xi"], (min(i1, i2), j1)
    if di == 0 and abs(dj) == 1:
        return KIND["eta"], (i1, min(j1, j2))
    if di == -dj and abs(di) == 1:
        return KIND["diag"], (min(i1, i2), min(j1, j2))
    return KIND["other"], (min(i1, i2), min(j1, j2))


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

# Time step: a Gershgorin bound of the largest eigenfrequency (springs to other disks count
# twice, wall springs once; the corner particle's two walls at angle alpha0 give
# kw (1 + |cos alpha0|)); rotations couple through ks at lever a. Cundall's local damping
# multiplies the force by (1 + damping) whenever it decelerates a particle, which raises
# the effective stiffness by that factor: without it, stiff walls (100 kn) at damping 0.7
# ring intermittently (unbalanced force bursts of 0.1 in a settled packing).
_cd = 1.0 + kt + kt * a * math.sqrt(m / INERTIA)
OMEGA2 = kn / m * max(2 * 4 * _cd, 2 * 3 * _cd + kw, 2 * 2 * _cd + kw * (1 + abs(c0)))
DT_SETTLE = P["dt_safety"] * 2.0 / math.sqrt(OMEGA2 * (1.0 + P["settle_damping"]))
DT_TURN = P["dt_safety"] * 2.0 / math.sqrt(OMEGA2 * (1.0 + P["damping"]))
O.dt = DT_SETTLE
T0 = math.sqrt(m / kn)


# --- measurements -------------------------------------------------------------------------
def v2(v):
    return np.array([v[0], v[1]])


def contact_table():
    """Every real interaction: ids, kind, label, forces on id2, contact point, normal (id1->id2)."""
    rows = []
    for I in O.interactions:
        if not I.isReal:
            continue
        kind, (ci, cj) = classify(I.id1, I.id2)
        fn, fs = I.phys.normalForce, I.phys.shearForce
        cp, nrm = I.geom.contactPoint, I.geom.normal
        rows.append((I.id1, I.id2, kind, ci, cj, fn[0], fn[1], fs[0], fs[1], cp[0], cp[1],
                     nrm[0], nrm[1], I.geom.penetrationDepth))
    arr = np.array(rows, dtype=float).reshape(-1, 14)
    return arr


def wall_frame(alpha):
    """Current tangent and inward normal of the turning wall after an opening alpha."""
    ang = SPIN * alpha
    rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    return rot @ T_WALL, rot @ N_WALL


def measures(alpha):
    """History row: max |F_t|/(mu F_n), number sliding, wall torques, unbalanced force, KE."""
    tab = contact_table()
    kind = tab[:, 2]
    disk = kind <= 2
    fn = np.hypot(tab[disk, 5], tab[disk, 6])
    fs = np.hypot(tab[disk, 7], tab[disk, 8])
    ratio = fs / (mu * np.maximum(fn, 1e-300)) if mu > 0 else np.zeros_like(fs)
    max_ratio = float(ratio.max()) if ratio.size else 0.0
    n_slide = int((ratio >= 1.0 - 1e-6).sum())
    t_w, n_w = wall_frame(alpha)
    # torque from the wall's own contacts: reaction into the lattice times lever from pivot
    wk = KIND["xi-wall"] if P["rotating"] == "xi" else KIND["eta-wall"]
    wsel = kind == wk
    f_on_disk = np.where((tab[wsel, 0] == TURNING)[:, None], 1.0, -1.0) * (tab[wsel, 5:7] + tab[wsel, 7:9])
    lever = (tab[wsel, 9:11] - PIVOT) @ t_w
    torque_wall = float((lever * (f_on_disk @ n_w)).sum()) / (m * g * D)
    # torque rebuilt from the disk-disk forces on the wall row (smooth with stiff walls):
    # R = -(F_contacts + m g) . n on each wall particle but the corner one (lever 0)
    f2 = tab[disk, 5:7] + tab[disk, 7:9]
    F = np.zeros((len(O.bodies), 2))
    np.add.at(F, tab[disk, 1].astype(int), f2)
    np.add.at(F, tab[disk, 0].astype(int), -f2)
    torque_row = 0.0
    for k in range(1, L):
        bid = ID_OF[(k, 0) if P["rotating"] == "xi" else (0, k)]
        f = F[bid] + m * GRAV
        pos = v2(O.bodies[bid].state.pos)
        torque_row += ((pos - PIVOT) @ t_w) * (-(f @ n_w))
    torque_row /= m * g * D
    ub = utils.unbalancedForce()
    ke = utils.kineticEnergy()
    return dict(max_ratio=max_ratio, n_sliding=n_slide, torque_row=torque_row,
                torque_wall=torque_wall, unbalanced=ub, kinetic=ke, n_contacts=int(disk.sum()))


def save_npz(path, **arrays):
    """Atomic: a reader never sees half a file."""
    tmp = path + ".part"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def save_json(path, obj):
    tmp = path + ".part"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=True)
    os.replace(tmp, path)


def snapshot(theta, alpha, idx):
    bodies = DISK_IDS
    st = [O.bodies[int(b)].state for b in bodies]
    pos = np.array([[s.pos[0], s.pos[1]] for s in st])
    ref = np.array([[s.refPos[0], s.refPos[1]] for s in st])
    rot = np.array([s.rot()[2] for s in st])
    vel = np.array([[s.vel[0], s.vel[1]] for s in st])
    wall = O.bodies[TURNING].state
    name = "snap_%03d.npz" % idx
    save_npz(os.path.join(OUT, name), theta=theta, alpha=alpha, iteration=O.iter, time=O.time,
             contacts=contact_table(), body_id=bodies, i=SITE_I, j=SITE_J, pos=pos, refpos=ref,
             rot=rot, vel=vel, wall_rot=wall.rot()[2])
    return {"theta": theta, "file": name, "iteration": O.iter}


def check_bounds(row, where):
    bad = [k for k in ("unbalanced", "kinetic") if not math.isfinite(row[k])]
    if bad:
        raise RuntimeError("DEM unstable (%s): %s is not finite" % (where, bad))
    if row["kinetic"] / N_DISKS > P["max_kinetic"] * m * g * D:
        raise RuntimeError("DEM unstable (%s): kinetic energy per particle %.3g > bound %.3g m g 2a "
                           "(time step too large?)" % (where, row["kinetic"] / N_DISKS, P["max_kinetic"]))
    if where == "rotation" and row["unbalanced"] > P["max_unbalanced"]:
        raise RuntimeError("DEM unstable (rotation): unbalanced force %.3g > bound %.3g at theta %.4f"
                           % (row["unbalanced"], P["max_unbalanced"], row.get("theta", float("nan"))))


# --- 1. settle frictionless ---------------------------------------------------------------
t_start = time.time()
RUN_ID = uuid.uuid4().hex
log("SCENE L=%d n=%d dt=%.4g / %.4g (settle / turn, %.4g / %.4g sqrt(m/kn)) kw=%g kn"
    % (L, N_DISKS, DT_SETTLE, DT_TURN, DT_SETTLE / T0, DT_TURN / T0, kw))
max_settle = int(P["settle_max_t0"] * T0 / DT_SETTLE)
CHUNK = 200
last_print = time.time()
while True:
    for _ in range(CHUNK):
        O.step()
    ke = utils.kineticEnergy()
    ub = utils.unbalancedForce()
    check_bounds(dict(unbalanced=ub, kinetic=ke), "settling")
    if time.time() - last_print > 5.0:
        log("PROGRESS settling it=%d unbalanced=%.3g it/s=%.0f" % (O.iter, ub, O.iter / (time.time() - t_start)))
        last_print = time.time()
    if ub < P["settle_tol"]:
        break
    if O.iter > max_settle:
        raise RuntimeError("settling did not reach unbalancedForce < %g in %d iterations (now %.3g): "
                           "time step too large or damping too small?" % (P["settle_tol"], O.iter, ub))
settle_iter, settle_seconds = O.iter, time.time() - t_start
log("SETTLED it=%d unbalanced=%.3g seconds=%.1f" % (settle_iter, ub, settle_seconds))

# The model's contacts must all be there, and nothing else (the masks did their job).
tab0 = contact_table()
kinds = tab0[:, 2].astype(int)
n_lattice = int(((kinds == 0) | (kinds == 1)).sum())
if n_lattice != L * (L - 1):
    raise RuntimeError("settled state has %d lattice contacts, expected L(L-1) = %d" % (n_lattice, L * (L - 1)))
if (kinds == KIND["other"]).any() or (not P["include_diagonal"] and (kinds == KIND["diag"]).any()):
    raise RuntimeError("settled state has contacts outside the model's lattice: %d diagonal, %d other"
                       % ((kinds == 2).sum(), (kinds == 5).sum()))
for kname in ("xi-wall", "eta-wall"):
    if int((kinds == KIND[kname]).sum()) != L:
        raise RuntimeError("%s carries %d particles, expected L = %d" % (kname, (kinds == KIND[kname]).sum(), L))

# --- 2. friction on, every shear force zero (the model's T = 0 at theta = 0) ---------------
for I in O.interactions:
    if I.isReal and I.id1 not in (XI_WALL, ETA_WALL) and I.id2 not in (XI_WALL, ETA_WALL):
        I.phys.tangensOfFrictionAngle = mu
        I.phys.shearForce = Vector3(0, 0, 0)
O.materials[disk_mat].frictionAngle = math.atan(mu)   # contacts made later (walls stay at 0)
O.engines[-1].damping = P["damping"]
O.dt = DT_TURN

history = []
snaps = [snapshot(0.0, 0.0, 0)]
row = measures(0.0)
row.update(theta=0.0, iteration=O.iter, rate=0.0)
history.append(row)

HIST_KEYS = ["theta", "max_ratio", "n_sliding", "torque_row", "torque_wall", "unbalanced",
             "kinetic", "n_contacts", "iteration", "rate"]


def save_history():
    arr = np.array([[h[k] for k in HIST_KEYS] for h in history], dtype=float)
    tmp = os.path.join(OUT, "history.csv.part")
    np.savetxt(tmp, arr, delimiter=",", header=",".join(HIST_KEYS), comments="", fmt="%.10g")
    os.replace(tmp, os.path.join(OUT, "history.csv"))


# --- 3. turn the wall, events at exact theta -------------------------------------------------
theta_end = P["theta_end"]
dh = P["history_dtheta"]
events = sorted(set([round(k * dh, 12) for k in range(1, int(math.floor(theta_end / dh + 1e-9)) + 1)]
                    + [t for t in P["snapshots"] if t > 0] + [theta_end]))
events = [t for t in events if 0 < t <= theta_end + 1e-12]
snap_set = set(t for t in P["snapshots"] if t > 0)
turn = O.engines[3]
turn.dead = False
alpha = 0.0
t_rot = time.time()
it_rot0 = O.iter
last_print = time.time()


def rate_now(max_ratio):
    if P["rate_elastic"] is not None and max_ratio < P["elastic_ratio"]:
        return P["rate_elastic"]
    return P["rate"]


max_ratio = 0.0
for theta_t in events:
    alpha_t = theta_t * RAD_PER_THETA
    w = rate_now(max_ratio)
    while alpha < alpha_t * (1 - 1e-13):
        n = int((alpha_t - alpha) / (w * O.dt))
        if n >= 1:
            n = min(n, 2000)
            turn.angularVelocity = SPIN * w
            for _ in range(n):
                O.step()
            alpha += n * w * O.dt
        else:
            # the last partial step lands exactly on the event's theta
            turn.angularVelocity = SPIN * (alpha_t - alpha) / O.dt
            O.step()
            alpha = alpha_t
        if time.time() - last_print > 5.0:
            ips = (O.iter - it_rot0) / (time.time() - t_rot)
            log("PROGRESS theta=%.3f it=%d it/s=%.0f unbalanced=%.3g sliding=%d"
                % (alpha / RAD_PER_THETA, O.iter, ips, utils.unbalancedForce(), history[-1]["n_sliding"]))
            last_print = time.time()
    row = measures(alpha)
    row.update(theta=theta_t, iteration=O.iter, rate=w)
    check_bounds(row, "rotation")
    history.append(row)
    max_ratio = row["max_ratio"]
    if any(abs(theta_t - s) < 1e-9 for s in snap_set):
        snaps.append(snapshot(theta_t, alpha, len(snaps)))
        save_history()
turn.dead = True
O.bodies[TURNING].state.vel = Vector3(0, 0, 0)
O.bodies[TURNING].state.angVel = Vector3(0, 0, 0)
save_history()

wall_angle = SPIN * O.bodies[TURNING].state.rot()[2]
import yade.config
meta = dict(
    status="done", run_id=RUN_ID, params=P, dt_settle=DT_SETTLE, dt=DT_TURN, dt_over_t0=DT_TURN / T0,
    settle_iterations=settle_iter, settle_seconds=settle_seconds,
    rotation_iterations=O.iter - it_rot0, rotation_seconds=time.time() - t_rot,
    total_seconds=time.time() - t_start, snapshots=snaps,
    theta_tracked=alpha / RAD_PER_THETA, theta_from_wall_orientation=wall_angle / RAD_PER_THETA,
    yade_version=yade.config.version, kinds=KIND,
)
save_json(os.path.join(OUT, "meta.json"), meta)
log("DONE theta=%.4f (wall orientation %.4f) seconds=%.1f" % (meta["theta_tracked"], meta["theta_from_wall_orientation"], meta["total_seconds"]))
