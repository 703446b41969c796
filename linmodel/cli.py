"""Command line: ``python -m linmodel run ...`` and ``python -m linmodel figures ...``.

Bad input gets one line naming the parameter and its allowed range, exit status 2, and
nothing written.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from . import cliargs
from .figures import make_figures
from .reduced.cli import add_reduced_command
from .scene import RUN, SceneError
from .simulate import METHODS, SOLVERS, check_run, simulate
from .solver import SolverError
from .steploop import KERNELS


@cliargs.entry_point("python -m linmodel")
def main(argv=None) -> int:
    p = cliargs.ArgumentParser(prog="python -m linmodel", description=__doc__)
    cliargs.add_version(p)
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=cliargs.ArgumentParser)
    r = sub.add_parser("run", help="rotate the wall and write snapshots")
    cliargs.add_scene_args(r, L=RUN.paper_L)
    cliargs.add_run_args(r)
    r.add_argument("--snapshots", type=cliargs.float_list, default=[], help="comma-separated thetas with full fields")
    r.add_argument("--method", choices=METHODS, default="fast",
                   help="fast: certified incremental loop; direct: one solve per step; cg: the paper's CG; "
                        "graded: coarse steps, refined toward the snapshots")
    r.add_argument("--grading", type=float, default=0.05, help="graded: step / distance to the next output")
    r.add_argument("--dtheta-min", type=float, default=RUN.dtheta, help="graded: smallest step")
    r.add_argument("--solver", choices=SOLVERS, default="splu", help="sparse direct solver (cholmod is optional)")
    r.add_argument("--no-stress", action="store_true", help="skip the stress tensor and phi_c")
    r.add_argument("--out", required=True, help="output folder (new, empty, or an earlier run's)")
    r.add_argument("--overwrite", action="store_true",
                   help="write into a folder that holds other files (only the project's own files are replaced)")
    r.add_argument("--force", action="store_true", help="run even if the memory estimate exceeds what is available")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument("--threads", type=int, default=1,
                   help="BLAS threads (one per run keeps runs on a shared machine from fighting over cores)")
    r.add_argument("--kernel", choices=KERNELS, default=None,
                   help="fast stepper's candidate loop (same results): compiled or the NumPy reference; "
                        "default: $LINMODEL_KERNEL, else numba where installed")
    f = sub.add_parser("figures", help="Figs. 3(a-c) and 4 of the paper as PNG")
    f.add_argument("--out", required=True, help="output folder for the PNG files")
    f.add_argument("--overwrite", action="store_true", help="write into a folder that holds other files")
    f.add_argument("--L", type=int, default=RUN.paper_L, help="particles along a wall")
    f.add_argument("--dtheta", type=float, default=RUN.dtheta, help="wall-angle step")
    f.add_argument("--theta", type=float, default=RUN.theta_end, help="wall angle of the snapshots")

    add_reduced_command(sub)
    a = p.parse_args(argv)
    if a.cmd == "reduced":
        return a.func(a)
    try:
        if a.cmd == "run":

            scene = cliargs.scene_from_args(a)
            check_run(a.theta_end, a.dtheta, a.snapshots, a.method, a.solver, a.grading, a.dtheta_min)
            # the final state is always kept: a run without --snapshots still has its fields
            snaps = sorted(set(a.snapshots) | {a.theta_end})
            res = simulate(scene, theta_end=a.theta_end, dtheta=a.dtheta, snapshots=snaps,
                           method=a.method, solver=a.solver, out=Path(a.out), progress=not a.quiet,
                           stress=not a.no_stress, grading=a.grading, dtheta_min=a.dtheta_min,
                           overwrite=a.overwrite, force=a.force, kernel=a.kernel, threads=a.threads)
            s = res.summary
            for w in s["warnings"]:
                print(f"python -m linmodel: warning: {w}", file=sys.stderr)
            print(json.dumps({k: s[k] for k in ("onset_theta", "onset_theta_exact", "n_slipped_total",
                                                "steps", "solves", "wall_seconds")}))
        else:

            for path in make_figures(Path(a.out), L=a.L, dtheta=a.dtheta, theta=a.theta, overwrite=a.overwrite):
                print(path)
    except SceneError as e:
        return cliargs.bad_input("python -m linmodel", e)
    except SolverError as e:  # a limit hit during the run (or a solver that is not installed)
        print(f"python -m linmodel: stopped: {e}", file=sys.stderr)
        return cliargs.EXIT_FAILED
    return 0
