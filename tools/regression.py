"""The model's paper-scene regression: what a change of package versions (or of code) moves.

Runs the model on Fig. 3's scene (L = 100, mu = 0.5, the paper's dtheta = 1e-4 to theta = 20)
and records, per quantity, the value this environment gives. ``--check`` compares a fresh run
with the committed reference (``tools/regression_reference.json``) and prints every quantity
with its relative change. The deterministic ones (the onset, the fields before it and just
after it) must agree to ``EXACT`` (exit 1 otherwise); the late ones come from the chaotic
competition of shear zones and are reported, with the round-off ensemble's spread they are
judged against elsewhere, not asserted here.

    python tools/regression.py --write            # record this environment's values
    python tools/regression.py --check            # what moved against the reference
    python tools/regression.py --check --L 30     # a quick look on the default scene
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from linmodel import Scene, simulate  # noqa: E402
from linmodel.provenance import environment  # noqa: E402

REFERENCE = ROOT / "tools" / "regression_reference.json"
EXACT = 1e-9  # relative: what round-off leaves of a deterministic quantity
EARLY = (2.0, 2.5)  # before the onset (2.196 at L = 100) and just after it, while it is deterministic
LATE = (4.0, 8.0, 12.0, 16.0, 20.0)


def measure(L: int, mu: float, theta_end: float, dtheta: float) -> dict:
    res = simulate(Scene(L=L, mu=mu), theta_end=theta_end, dtheta=dtheta,
                   snapshots=[t for t in EARLY if t <= theta_end])
    out = dict(onset_theta=res.onset_theta, onset_theta_exact=res.onset_theta_exact)
    e = res.ops.lat.is_eta
    for th in EARLY:
        if th <= theta_end:
            s = res.state(th)
            out[f"norm N, theta {th:g}"] = float(np.linalg.norm(s.N))
            out[f"norm T, theta {th:g}"] = float(np.linalg.norm(s.T))
            out[f"eta slip field norm, theta {th:g}"] = float(np.linalg.norm((s.Psi - res.Psi0)[e]))
    h = res.history.set_index("theta")
    late = {}
    for th in LATE:
        if th <= theta_end:
            row = h.iloc[int(np.argmin(np.abs(h.index.to_numpy() - th)))]
            late[f"total slip, theta {th:g}"] = float(row["total_slip"])
            late[f"wall torque, theta {th:g}"] = float(row["wall_torque"])
            late[f"slipped contacts, theta {th:g}"] = float(row["n_slipped_total"])
    return dict(scene=dict(L=L, mu=mu, theta_end=theta_end, dtheta=dtheta), deterministic=out, late=late,
                environment=environment(), wall_seconds=res.summary["wall_seconds"])


def _rel(a, b):
    if a is None or b is None:
        return 0.0 if a == b else float("inf")
    return abs(b - a) / max(abs(a), 1e-300) if a != b else 0.0


def compare(ref: dict, new: dict) -> tuple[list, bool]:
    rows, ok = [], True
    for part in ("deterministic", "late"):
        for k, a in ref[part].items():
            b = new[part].get(k)
            r = _rel(a, b)
            bad = part == "deterministic" and not r <= EXACT
            ok &= not bad
            rows.append((part, k, a, b, r, "MOVED" if bad else ""))
    return rows, ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true", help="record this environment's values as the reference")
    mode.add_argument("--check", action="store_true", help="compare a fresh run with the reference")
    ap.add_argument("--reference", type=Path, default=REFERENCE)
    ap.add_argument("--L", type=int, default=None, help="scene size (default: the reference's, 100)")
    args = ap.parse_args(argv)
    if args.write:
        new = measure(args.L or 100, 0.5, 20.0, 1e-4)
        args.reference.write_text(json.dumps(new, indent=1, sort_keys=True) + "\n")
        print(f"wrote {args.reference} ({new['wall_seconds']:.0f} s)")
        return 0
    try:
        ref = json.loads(args.reference.read_text())
    except (OSError, ValueError) as e:
        print(f"regression: no reference to check against ({e}); make one with --write", file=sys.stderr)
        return 2
    sc = ref["scene"]
    if args.L is not None and args.L != sc["L"]:
        print(f"regression: the reference is at L = {sc['L']}; --L {args.L} has nothing to compare with",
              file=sys.stderr)
        return 2
    new = measure(sc["L"], sc["mu"], sc["theta_end"], sc["dtheta"])
    rows, ok = compare(ref, new)
    env_a, env_b = ref["environment"]["packages"], new["environment"]["packages"]
    moved = {k: (env_a.get(k), env_b.get(k)) for k in sorted(set(env_a) | set(env_b)) if env_a.get(k) != env_b.get(k)}
    print("packages that differ from the reference's:", ", ".join(f"{k} {a} -> {b}" for k, (a, b) in moved.items())
          or "none")
    print(f"{'part':<14}{'quantity':<40}{'reference':>22}{'now':>22}{'rel. change':>13}")
    for part, k, a, b, r, flag in rows:
        print(f"{part:<14}{k:<40}{a!s:>22}{b!s:>22}{r:>13.2e} {flag}")
    print(("deterministic quantities agree to %g" % EXACT) if ok else
          "deterministic quantities MOVED beyond %g: this environment changes the model's results" % EXACT)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
