"""``python -m linmodel reduced ...``: the reduced model of Sec. 4 (eqs. 22-25, or eq. 27) on a
scene, with the paper's loop; writes summary.json, history.csv and one folder per snapshot
(contacts.csv, sites.csv). Bad input: one line naming the parameter and its range, exit 2."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from .scene import SceneError


def add_reduced_command(subparsers):
    """Register the ``reduced`` subcommand on an argparse subparsers object."""
    from .cli import _floats, add_scene_args

    r = subparsers.add_parser("reduced", help="the reduced equations of Sec. 4 with the paper's loop")
    add_scene_args(r)
    r.add_argument("--dtheta", type=float, default=1e-3)
    r.add_argument("--theta-end", type=float, default=20.0)
    r.add_argument("--snapshots", type=_floats, default=[])
    r.add_argument("--refine", type=int, default=1, help="eta' steps per lattice step (odd, >= 1)")
    r.add_argument("--form", default="eq24", help="eq24 (eqs. 22-25, default) or eq27 (long-wavelength)")
    r.add_argument("--N0", default="full", help="initial normal forces: full (the full model's) or paper")
    r.add_argument("--out", required=True)
    r.set_defaults(func=run_reduced)
    return r


def run_reduced(args) -> int:
    """Run the reduced loop for parsed ``args``; 0 on success, 2 on bad input (one line)."""
    from . import io
    from .cli import scene_from_args
    from .reduced_solver import simulate_reduced

    try:
        scene = scene_from_args(args)
        res = simulate_reduced(scene, theta_end=args.theta_end, dtheta=args.dtheta, snapshots=args.snapshots,
                               refine=args.refine, form=args.form, N0=args.N0)
    except SceneError as e:
        print(f"python -m linmodel reduced: error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    io.write_csv(out / "history.csv", res.history)
    for th in sorted(res.snapshots):
        contacts, sites = res.snapshot(th)
        io.write_csv(out / f"theta_{th:.4f}" / "contacts.csv", contacts)
        io.write_csv(out / f"theta_{th:.4f}" / "sites.csv", sites)
    io.write_json(out / "summary.json", res.summary)
    s = res.summary
    print(json.dumps({k: s[k] for k in ("mu_prime", "onset_theta", "onset_theta_exact", "solves", "wall_seconds")}))
    return 0
