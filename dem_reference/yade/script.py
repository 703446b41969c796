"""From a (Scene, Protocol, YadeOptions) triple, the text of one standalone, readable YADE script.

The script is the whole DEM experiment: build the lattice of disks and the two walls, settle
frictionless, switch friction on with zero shear forces, turn the wall, write one raw frame
per history angle under ``out=DIR/frames``. It imports nothing of this project, so a user can
run it with the stock launcher (``yade -n -x scene.py out=DIR``; that one opens network ports)
or through ``dem_reference`` (which does not), and override any parameter as ``key=value``.
"""
from __future__ import annotations

import dataclasses
import math
import pprint
from pathlib import Path

from linmodel.scene import Scene

from ..engine import RequestError
from ..geometry import Geometry
from ..protocol import Protocol

TEMPLATE = Path(__file__).with_name("scene_template.py")
SCRIPT = "scene.py"


@dataclasses.dataclass(frozen=True)
class YadeOptions:
    """What the YADE side chooses for itself (LIGGGHTS has no Cundall local damping).

    settle_damping  Cundall local damping while settling (frictionless, so it cannot bias T)
    damping         local damping while the wall turns, from the first contact at
                    ``elastic_ratio`` of its Coulomb limit on (the sliding phase). It lags the
                    elastic response: at L = 30, theta = 2, 1e-3 theta per sqrt(m/kn), the T field
                    is off the model's by 1.5% at damping 0.7, 0.24% at 0.3 (0.16% at half the
                    rate); 0.1 where contacts slide lets a zone at L = 30 turn 27.6 deg from eta
                    in the window (12, 14] (the comparison asks < 25; python -m comparisons run
                    --L 30 --engine yade --yade-damping 0.1)
    damping_elastic local damping while every contact is below ``elastic_ratio`` of its limit.
                    Cundall's damping makes the packing lead the wall there: at theta = 2 YADE's
                    T field is the model's at theta + 0.0115 (L = 100) and + 0.0037 (L = 30) at
                    0.3, + 0.0033 and - 0.0007 at 0.1 (benchmarks/results/yade_damping_L*.csv)
    vtk_every       also write YADE's own VTK files (yade.export.VTKExporter: the disks and the
                    interactions) every this many history intervals, under vtk/ in the result;
                    0: none
    """

    settle_damping: float = 0.7
    damping: float = 0.3
    damping_elastic: float = 0.1
    vtk_every: int = 0

    def __post_init__(self):
        for name in ("settle_damping", "damping", "damping_elastic"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v < 1.0):
                raise RequestError(f"{name} (local damping) must be in [0, 1), got {v!r}")
        if isinstance(self.vtk_every, bool) or int(self.vtk_every) != self.vtk_every or self.vtk_every < 0:
            raise RequestError(f"vtk_every must be an integer >= 0 (history intervals), got {self.vtk_every!r}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **kw) -> "YadeOptions":
        return dataclasses.replace(self, **kw)


def time_steps(g: Geometry, options: YadeOptions):
    """(settling, turning) time steps: the Gershgorin bound lowered by ``sqrt(1 + damping)``
    (the larger of the two turning dampings: one step for both phases):
    Cundall's local damping multiplies the force by (1 + damping) whenever it decelerates a
    particle, which raises the effective stiffness by that factor (without it, stiff walls at
    damping 0.7 ring intermittently)."""
    w, safety = g.omega_max(), g.protocol.dt_safety
    return (safety * 2.0 / (w * math.sqrt(1.0 + options.settle_damping)),
            safety * 2.0 / (w * math.sqrt(1.0 + max(options.damping, options.damping_elastic))))


def check(scene: Scene, protocol: Protocol):
    """Both wall conditions can be run: frictionless boxes (sliding) or wall particles moved
    with the wall (fixed)."""


def script_params(scene: Scene, protocol: Protocol, options: YadeOptions) -> dict:
    """Every number the script needs, in the DEM's physical units."""
    check(scene, protocol)
    g = Geometry(scene, protocol)
    u = protocol.units
    dt_settle, dt_turn = time_steps(g, options)
    return dict(
        L=scene.L, mu=scene.mu, kt=scene.kt, alpha0=scene.alpha0, phig=scene.phig,
        rotating=scene.rotating, walls=scene.walls, kw=g.kw, kw_from_scene=scene.kw is not None,
        diameter=u.diameter, m=u.m, g=u.g, kn=u.kn,
        settle_tol=protocol.settle_tol, settle_damping=options.settle_damping,
        damping=options.damping, damping_elastic=options.damping_elastic, rate=protocol.rate, rate_elastic=protocol.rate_elastic,
        elastic_ratio=protocol.elastic_ratio, include_diagonal=protocol.include_diagonal,
        rate_fast=protocol.rate_fast, near_limit=protocol.near_limit, event_unbalanced=protocol.event_unbalanced,
        control_every=max(1, int(round(protocol.control_t0 * u.t0 / dt_turn))),
        relax_unbalanced=protocol.relax_unbalanced,
        relax_max_iterations=max(1, int(round(protocol.relax_max_t0 * u.t0 / dt_turn))),
        theta_end=protocol.theta_end, snapshots=list(protocol.snapshots),
        history_dtheta=protocol.history_dtheta, dt_settle=dt_settle, dt_turn=dt_turn,
        max_unbalanced=protocol.max_unbalanced, max_kinetic=protocol.max_kinetic,
        settle_max_t0=protocol.settle_max_t0, settle_start=protocol.settle_start, vtk_every=int(options.vtk_every),
    )


def _header(scene: Scene, protocol: Protocol, p: dict) -> str:
    u = protocol.units
    walls = (f"elastic model walls, kw = {p['kw']:g} kn (scene.kw)" if p["kw_from_scene"]
             else f"rigid model walls, proxied by kw = {p['kw']:g} kn")
    lines = [
        "V-container of Kitsunezaki's lattice model, YADE scene (generated by dem_reference).",
        "",
        f"Scene: {scene.to_dict()}",
        f"Walls: frictionless boxes; {walls}.",
        "",
        "UNITS (model's rescaled units in brackets):",
        f"  disk diameter 2a = {u.diameter:g}   [length unit 2a]",
        f"  disk mass m = {u.m:g}, gravity |g| = {u.g:g}   [force unit m g = {u.force:g}]",
        f"  normal stiffness kn = {u.kn:g}, tangential ks = kt kn = {scene.kt * u.kn:g}",
        f"  displacement unit m g / kn = {u.displacement:g}; elastic time sqrt(m/kn) = {u.t0:g}",
        f"  theta = 2a kn (alpha - alpha0) / (m g): theta = 1 is {u.angle_from_theta(1.0):g} rad",
        f"  wall rate {protocol.rate:g} rad/time = {u.theta_rate(protocol.rate):g} theta/time"
        + (f"; {protocol.rate_elastic:g} rad/time while every contact is below "
           f"{protocol.elastic_ratio:g} of its Coulomb limit" if protocol.rate_elastic else ""),
        "  time steps dt_settle, dt_turn: from dem_reference's stability bound (change kn, kw or",
        "  the damping and they must be derived again)",
        "",
        "Bodies: id 0 xi-wall (tangent to row j = 0), id 1 eta-wall (tangent to column i = 0),",
        "then disks in linmodel.lattice order (j outer, i inner) at 2a (i xi + j eta).",
        "Output: DIR/frames/frame_NNNNN.npz (one per history angle) and DIR/engine.json.",
        "Run:  yade -n -x THIS_FILE out=DIR [key=value ...]   (stock launcher; opens a TCP prompt and XMLRPC)",
        "  or  yade-batch table.txt THIS_FILE                 (columns named as the keys of P)",
        "  or  python -m dem_reference run --engine yade ...  (no network port)",
    ]
    return '"""' + "\n".join(lines) + '\n"""'


def _start_text(g: Geometry) -> str:
    if g.protocol.settle_start == "lattice":
        return "None"
    return "[" + ",".join(f"{v:.9e}" for v in g.start_displacements().ravel()) + "]"


def script_text(scene: Scene, protocol: Protocol | None = None, options: YadeOptions | None = None) -> str:
    protocol = protocol or Protocol()
    options = options or YadeOptions()
    p = script_params(scene, protocol, options)
    text = TEMPLATE.read_text()
    text = text.replace("__HEADER__", _header(scene, protocol, p), 1)
    text = text.replace("__PARAMS__", pprint.pformat(p, sort_dicts=True, width=96), 1)
    text = text.replace("__START__", _start_text(Geometry(scene, protocol)), 1)
    return text
