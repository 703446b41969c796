"""The command-line conventions every CLI of the project shares: the scene's options, defaults
shown in ``--help``, ``--version``, and bad input as one line with exit status 2."""
from __future__ import annotations

import argparse
import functools
import sys

from .scene import ROTATING, RUN, WALL_BCS, Scene

EXIT_BAD_INPUT = 2  # argparse's own convention, used for every parameter check
EXIT_FAILED = 1  # a run that started and failed (engine error, numerical limit)


def version() -> str:
    try:
        from importlib.metadata import version as _v

        return _v("kitsunezaki-lattice")
    except Exception:  # not installed as a package (a plain checkout on sys.path)
        return "unknown"


class ArgumentParser(argparse.ArgumentParser):
    """argparse with defaults in every help line, and errors as one line without the usage."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, **kw)

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


EXIT_INTERRUPTED = 130  # the shell's convention for a run stopped by Ctrl-C (SIGINT)


def entry_point(prog: str):
    """Wrap a CLI's ``main``: Ctrl-C is one line and exit 130 (what a run had finished stays, its
    output folder says so), not a traceback."""
    def wrap(main):
        @functools.wraps(main)
        def run(argv=None) -> int:
            try:
                return main(argv)
            except KeyboardInterrupt:
                print(f"{prog}: interrupted (finished snapshots and cached runs are kept)", file=sys.stderr)
                return EXIT_INTERRUPTED
        return run
    return wrap


def add_version(p: argparse.ArgumentParser):
    p.add_argument("--version", action="version", version=f"%(prog)s {version()}")


def bad_input(prog: str, message) -> int:
    """Report a parameter error the way argparse does; the exit status to return."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def float_list(text: str):
    """``"1,2.5,5"`` -> ``[1.0, 2.5, 5.0]`` (argparse type)."""
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_scene_args(p, L: int = 30):
    """The options of ``linmodel.Scene``, named as its fields."""
    d = Scene(L=max(L, 2))
    p.add_argument("--L", type=int, default=L, help="particles along a wall (>= 2)")
    p.add_argument("--mu", type=float, default=d.mu, help="friction coefficient (>= 0)")
    p.add_argument("--kt", type=float, default=d.kt, help="tangential stiffness k_t / k_n (> 0)")
    p.add_argument("--alpha0", type=float, default=d.alpha0, help="opening angle of the V, degrees, in (10, 170)")
    p.add_argument("--phig", type=float, default=d.phig,
                   help="tilt of the bisector from gravity, degrees, |phig| < alpha0/2")
    p.add_argument("--walls", choices=WALL_BCS, default=d.walls,
                   help="sliding: frictionless walls (the paper's); fixed: wall particles move with the wall")
    p.add_argument("--rotating", choices=ROTATING, default=d.rotating,
                   help="which wall turns: xi (clockwise, the paper's) or eta")
    p.add_argument("--kw", type=float, default=None,
                   help="elastic wall stiffness / k_n; not given: the paper's rigid walls")


def add_run_args(p, dtheta: float = RUN.dtheta):
    """The wall's run: its step and last angle (``linmodel.scene.RUN``)."""
    p.add_argument("--dtheta", type=float, default=dtheta, help="wall-angle step (the paper's: %g)" % RUN.dtheta)
    p.add_argument("--theta-end", type=float, default=RUN.theta_end, help="last wall angle theta")


def scene_from_args(a) -> Scene:
    return Scene(L=a.L, mu=a.mu, kt=a.kt, alpha0=a.alpha0, phig=a.phig, walls=a.walls,
                 rotating=a.rotating, kw=a.kw)
