"""The numbers of a LIGGGHTS deck, computed once from the geometry and the options: its index
variables (everything ``liggghts -var`` may override) and the context its sections are written from."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from linmodel.scene import Scene

from ..geometry import Geometry
from ..protocol import Protocol
from .datafiles import _fmt
from .layout import DeckGeometry
from .options import LiggghtsOptions


def deck_variables(dg: DeckGeometry) -> dict:
    """The deck's ``index`` variables (name -> (value, comment)): everything ``-var`` may override."""
    g, o = dg.g, dg.options
    u, sc = g.units, g.scene
    kn, kt, kw = u.kn, sc.kt * u.kn, g.kw * u.kn
    meff_dd, meff_dw = 0.5 * u.m, u.m
    # LIGGGHTS' gamman / gammat are per effective mass: c = gamma m_eff; critical c = 2 sqrt(k m_eff)
    n_h, omega, n_int, _ = dg.turning_plan()
    w0 = math.sqrt(u.kn / u.m)
    return dict(
        kn=(kn, "normal stiffness, disk-disk"), kt=(kt, "tangential stiffness kt kn"),
        kw=(kw, "wall stiffness"), mu=(sc.mu, "friction between disks (walls: 0)"),
        gn_dd=(2 * o.zeta * math.sqrt(kn / meff_dd), f"normal dashpot, {o.zeta:g} of critical, per effective mass"),
        gn_dw=(2 * o.zeta * math.sqrt(kw / meff_dw), "the same against a wall"),
        gt_dd=(2 * o.zeta_t * math.sqrt(kt / meff_dd), f"tangential dashpot, {o.zeta_t:g} of critical"),
        gt_dw=(2 * o.zeta_t * math.sqrt(kt / meff_dw), "the same against a wall"),
        drag_settle=(o.viscous_settle * w0 * u.m, "global drag while settling (frictionless)"),
        drag_turn=(o.viscous_turn * w0 * u.m, "global drag while the wall turns"),
        dt=(dg.dt(), "time step (stability bound of the damped lattice: derive again with kn, kw, gn)"),
        omega=(omega, "wall angular rate, rad per time unit"),
        n_h=(n_h, "steps per history interval: n_h dt omega is one history_dtheta"),
        grav=(u.g, "|g|"),
        settle_tol=(g.protocol.settle_tol, "settled once the unbalanced force is below this"),
        dither_sigma=(dg.dither_sigma(), "random force per disk while turning (LiggghtsOptions.dither)"),
    )



@dataclasses.dataclass(frozen=True)
class DeckContext:
    """Every number the deck's sections use, computed once from the geometry and the options."""

    g: Geometry
    options: LiggghtsOptions
    variables: str  # the block of index variables
    dt: float
    omega: float
    n_h: int  # steps per history interval
    n_int: int  # history intervals
    n_chunks: int  # chunks of check_every intervals
    rest: int  # intervals after the last whole chunk
    meanf: float  # the model's mean contact force (unbalanced-force scale)
    grav: np.ndarray  # gravity in the engine frame
    R: np.ndarray  # the engine frame's rotation
    max_settle_chunks: int
    ke_bound: float  # kinetic energy per particle that means unstable
    axis: str  # the turning wall's rotation axis
    excl: str  # the neighbour exclusion that removes the diagonal pairs
    walls: str  # how the model's walls are represented, for the header
    atom_fmt: str
    scene: Scene
    protocol: Protocol
    u: object  # the protocol's units
    n: int  # disks
    t0: float  # elastic time sqrt(m / k_n)
    chunk: int  # history intervals per stability check


def deck_context(dg: DeckGeometry) -> DeckContext:
    g, options = dg.g, dg.options
    scene, protocol = g.scene, g.protocol
    u = protocol.units
    V = deck_variables(dg)
    dt = V["dt"][0]
    _, _, n_int, _ = dg.turning_plan()
    width = max(len(k) for k in V)
    variables = "\n".join(f"variable        {k:<{width}} index {_fmt(v) if isinstance(v, float) else v}   # {c}"
                          for k, (v, c) in V.items())
    n_chunks, rest = divmod(n_int, options.check_every)
    return DeckContext(
        g=g, options=options, variables=variables, dt=dt, omega=V["omega"][0], n_h=V["n_h"][0], n_int=n_int,
        n_chunks=n_chunks, rest=rest, meanf=g.mean_contact_force(), grav=np.array(scene.gravity) @ dg.frame.R.T, R=dg.frame.R,
        max_settle_chunks=max(1, math.ceil(protocol.settle_max_t0 * u.t0 / dt / options.settle_chunk)),
        ke_bound=protocol.max_kinetic * u.m * u.g * u.diameter, axis="0 0 -1" if g.spin < 0 else "0 0 1",
        excl="" if protocol.include_diagonal else " exclude type 1 1 exclude type 2 2",
        walls=("rigid model walls, proxied by" if scene.kw is None else "elastic model walls,") + f" kw = {g.kw:g} kn",
        atom_fmt="%d %d " + " ".join(["%.17g"] * 10), scene=scene, protocol=protocol, u=u, n=scene.n_sites,
        t0=u.t0, chunk=options.check_every,
    )


