"""``python -m linmodel reduced ...``: the reduced model of Sec. 4 (eqs. (22)-(25), or eq. (27)) on a
scene, with the paper's loop; writes summary.json, history.csv and one folder per snapshot
(contacts.csv, sites.csv). Bad input: one line naming the parameter and its range, exit 2."""
from __future__ import annotations

import json

from .. import infra
from ..cliargs import add_run_args, add_scene_args, bad_input, float_list, scene_from_args
from ..outdir import OutputFolder
from ..result import snapshot_name
from ..scene import RUN, SceneError
from .solver import simulate_reduced


def add_reduced_command(subparsers):
    """Register the ``reduced`` subcommand on an argparse subparsers object."""
    r = subparsers.add_parser("reduced", help="the reduced equations of Sec. 4 with the paper's loop")
    add_scene_args(r, L=RUN.paper_L)
    add_run_args(r, dtheta=RUN.reduced_dtheta)
    r.add_argument("--snapshots", type=float_list, default=[], help="comma-separated thetas with full fields")
    r.add_argument("--refine", type=int, default=1, help="eta' steps per lattice step (odd, >= 1)")
    r.add_argument("--form", choices=("eq24", "eq27"), default="eq24",
                   help="eq24: eqs. (22)-(25); eq27: the long-wavelength limit")
    r.add_argument("--N0", choices=("full", "paper"), default="full",
                   help="initial normal forces: the full model's, or the paper's -g_eta (L-1-i-j)")
    r.add_argument("--out", required=True, help="output folder (new, empty, or an earlier run's)")
    r.add_argument("--overwrite", action="store_true", help="write into a folder that holds other files")
    r.set_defaults(func=run_reduced)
    return r


def run_reduced(args) -> int:
    """Run the reduced loop for parsed ``args``; 0 on success, 2 on bad input (one line)."""

    try:
        scene = scene_from_args(args)
        folder = OutputFolder(args.out, "linmodel reduced", overwrite=args.overwrite,
                              outputs=["history.csv", "summary.json"] + [snapshot_name(t) for t in args.snapshots])
        res = simulate_reduced(scene, theta_end=args.theta_end, dtheta=args.dtheta, snapshots=args.snapshots,
                               refine=args.refine, form=args.form, N0=args.N0)
    except SceneError as e:
        return bad_input("python -m linmodel reduced", e)
    with folder:
        infra.write_csv(folder.record("history.csv"), res.history)
        for th in sorted(res.snapshots):
            contacts, sites = res.snapshot(th)
            with folder.folder(snapshot_name(th)) as d:
                infra.write_csv(d / "contacts.csv", contacts)
                infra.write_csv(d / "sites.csv", sites)
        infra.write_json(folder.record("summary.json"), res.summary)
    s = res.summary
    print(json.dumps({k: s[k] for k in ("mu_prime", "onset_theta", "onset_theta_exact", "solves", "wall_seconds")}))
    return 0
