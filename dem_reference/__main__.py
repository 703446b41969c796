"""Command line: ``python -m dem_reference run --L 10 --out DIR`` or ``write-script``."""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from linmodel.scene import Scene, SceneError

from .protocol import Protocol, ProtocolError, default_protocol
from .reader import load
from .runner import DEFAULT_CACHE, DEMError, run
from .yade_script import ScriptError, write_script


def _parser():
    ap = argparse.ArgumentParser(prog="python -m dem_reference", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "write-script"):
        p = sub.add_parser(name)
        p.add_argument("--L", type=int, default=30)
        p.add_argument("--mu", type=float, default=0.5)
        p.add_argument("--kt", type=float, default=0.1)
        p.add_argument("--alpha0", type=float, default=60.0)
        p.add_argument("--phig", type=float, default=-15.0)
        p.add_argument("--rotating", choices=("xi", "eta"), default="xi")
        p.add_argument("--kw", type=float, default=None,
                       help="scene wall stiffness in kn (default: rigid model walls, DEM walls 100 kn)")
        p.add_argument("--theta-end", type=float, default=20.0)
        p.add_argument("--snapshots", type=str, default=None, help="comma-separated thetas")
        p.add_argument("--rate", type=float, default=None, help="wall rate, rad per time unit")
        p.add_argument("--rate-elastic", type=float, default=None)
        p.add_argument("--history-dtheta", type=float, default=None)
        p.add_argument("--include-diagonal", action="store_true")
        p.add_argument("--wall-time-limit", type=float, default=None)
        p.add_argument("--out", type=Path, required=(name == "write-script"),
                       help="run: copy the result directory here; write-script: the script path")
        if name == "run":
            p.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
            p.add_argument("--force", action="store_true", help="rerun even if cached")
    return ap


def _scene_protocol(a):
    scene = Scene(L=a.L, mu=a.mu, kt=a.kt, alpha0=a.alpha0, phig=a.phig, rotating=a.rotating, kw=a.kw)
    kw = dict(theta_end=a.theta_end, include_diagonal=a.include_diagonal)
    if a.snapshots is not None:
        kw["snapshots"] = tuple(float(t) for t in a.snapshots.split(",") if t.strip())
    else:
        kw["snapshots"] = tuple(t for t in Protocol().snapshots if t <= a.theta_end)
    for name in ("rate", "rate_elastic", "history_dtheta", "wall_time_limit"):
        if getattr(a, name) is not None:
            kw[name] = getattr(a, name)
    return scene, default_protocol(scene, **kw)


def main(argv=None):
    a = _parser().parse_args(argv)
    try:
        scene, prot = _scene_protocol(a)
        if a.cmd == "write-script":
            print(write_script(scene, prot, a.out))
            return 0
        path = run(scene, prot, a.cache, force=a.force)
        if a.out is not None:
            if a.out.exists():
                shutil.rmtree(a.out)
            shutil.copytree(path, a.out)
            path = a.out
        r = load(path)
        print(json.dumps({"path": str(path), "onset_theta": r.onset(),
                          "wall_seconds": r.meta.get("wall_seconds"),
                          "settle_seconds": r.meta["settle_seconds"],
                          "rotation_iterations": r.meta["rotation_iterations"]}, indent=1))
        return 0
    except (SceneError, ProtocolError, ScriptError, DEMError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
