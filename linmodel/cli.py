"""Command line: ``python -m linmodel run ...`` and ``python -m linmodel figures ...``.

Bad input gets one line naming the parameter and its allowed range, exit status 2, and
nothing written.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .scene import Scene, SceneError
from .solver import SolverError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as argparse does, but without the usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def _floats(text: str):
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_scene_args(p):
    p.add_argument("--L", type=int, default=100, help="particles along a wall (>= 2)")
    p.add_argument("--mu", type=float, default=0.5, help="friction coefficient (>= 0)")
    p.add_argument("--kt", type=float, default=0.1, help="k_t / k_n (> 0)")
    p.add_argument("--alpha0", type=float, default=60.0, help="opening angle, degrees, in (10, 170)")
    p.add_argument("--phig", type=float, default=-15.0, help="tilt of the bisector from gravity, degrees")
    p.add_argument("--walls", default="sliding", help="sliding (paper) or fixed")
    p.add_argument("--rotating", default="xi", help="which wall turns: xi (paper) or eta")
    p.add_argument("--kw", type=float, default=None, help="elastic wall stiffness / k_n (default: rigid)")


def scene_from_args(a) -> Scene:
    return Scene(L=a.L, mu=a.mu, kt=a.kt, alpha0=a.alpha0, phig=a.phig, walls=a.walls,
                 rotating=a.rotating, kw=a.kw)


def main(argv=None) -> int:
    p = _Parser(prog="python -m linmodel", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="rotate the wall and write snapshots")
    add_scene_args(r)
    r.add_argument("--dtheta", type=float, default=1e-4)
    r.add_argument("--theta-end", type=float, default=20.0)
    r.add_argument("--snapshots", type=_floats, default=[])
    r.add_argument("--method", default="fast",
                   help="fast (default), direct, cg (the paper's) or graded (coarse steps, refined toward snapshots)")
    r.add_argument("--grading", type=float, default=0.05, help="graded: step / distance to the next output")
    r.add_argument("--dtheta-min", type=float, default=1e-4, help="graded: smallest step")
    r.add_argument("--solver", default="splu", help="splu or cholmod")
    r.add_argument("--no-stress", action="store_true", help="skip the stress tensor and phi_c")
    r.add_argument("--out", required=True)
    r.add_argument("--quiet", action="store_true")
    f = sub.add_parser("figures", help="Figs. 3(a-c) and 4 of the paper as PNG")
    f.add_argument("--out", required=True)
    f.add_argument("--L", type=int, default=100)
    f.add_argument("--dtheta", type=float, default=1e-4)
    f.add_argument("--theta", type=float, default=20.0)
    from .reduced_cli import add_reduced_command

    add_reduced_command(sub)
    a = p.parse_args(argv)
    if a.cmd == "reduced":
        return a.func(a)
    try:
        if a.cmd == "run":
            from .simulate import _check_run, simulate

            scene = scene_from_args(a)
            _check_run(a.theta_end, a.dtheta, a.snapshots, a.method, a.solver, a.grading, a.dtheta_min)
            out = Path(a.out)
            res = simulate(scene, theta_end=a.theta_end, dtheta=a.dtheta, snapshots=a.snapshots,
                           method=a.method, solver=a.solver, out=out, progress=not a.quiet,
                           stress=not a.no_stress, grading=a.grading, dtheta_min=a.dtheta_min)
            s = res.summary
            print(json.dumps({k: s[k] for k in ("onset_theta", "onset_theta_exact", "n_slipped_total",
                                                "steps", "solves", "wall_seconds")}))
        else:
            from .figures import make_figures

            for path in make_figures(Path(a.out), L=a.L, dtheta=a.dtheta, theta=a.theta):
                print(path)
    except SceneError as e:
        print(f"python -m linmodel: error: {e}", file=sys.stderr)
        return 2
    except SolverError as e:  # a limit hit during the run (or a solver that is not installed)
        print(f"python -m linmodel: stopped: {e}", file=sys.stderr)
        return 1
    return 0
