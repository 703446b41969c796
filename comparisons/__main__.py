"""``python -m comparisons run --engine yade --L 30 ... --out reports/compare``."""
import sys

from linmodel.cliargs import ArgumentParser as _Parser, add_scene_args, scene_from_args
from linmodel.scene import SceneError


def main(argv=None) -> int:
    p = _Parser(prog="python -m comparisons", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="model against DEM on one scene, with a report")
    add_scene_args(r)
    r.set_defaults(L=30)
    r.add_argument("--engine", default="yade", help="yade, liggghts or all")
    r.add_argument("--theta-end", type=float, default=20.0)
    r.add_argument("--dtheta", type=float, default=1e-4, help="the model's step")
    r.add_argument("--out", default="reports/compare")
    r.add_argument("--cache", default=".cache/dem")
    r.add_argument("--quiet", action="store_true")
    r.add_argument("--np", type=int, default=1, help="MPI processes for LIGGGHTS (mpirun)")
    r.add_argument("--rate-factor", type=float, default=None,
                   help="DEM wall rate where contacts slide, as a fraction of dem_reference's default (0.25)")
    a = p.parse_args(argv)
    engines = {"yade": ("yade",), "liggghts": ("liggghts",), "all": ("yade", "liggghts")}.get(a.engine)
    if engines is None:
        print(f"python -m comparisons: error: --engine must be yade, liggghts or all, got {a.engine!r}", file=sys.stderr)
        return 2
    try:
        scene = scene_from_args(a)
        if not (a.theta_end >= 1 and a.theta_end < 1e4):
            raise SceneError(f"theta_end must be in [1, 1e4), got {a.theta_end}")
        from .driver import run_compare

        s = run_compare(scene, engines=engines, theta_end=a.theta_end, dtheta=a.dtheta, out=a.out,
                        cache=a.cache, progress=not a.quiet, np=a.np,
                        **({} if a.rate_factor is None else {"rate_factor": a.rate_factor}))
    except SceneError as e:
        print(f"python -m comparisons: error: {e}", file=sys.stderr)
        return 2
    for c in s["comparisons"]:
        print(f"{c['a']} vs {c['b']}: {c['passed']}/{c['asserted']} pass")
    print(f"report: {a.out}/report.md")
    return 0


sys.exit(main())
