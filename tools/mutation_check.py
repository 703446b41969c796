"""Mutation check: do the engine-free tests catch small, plausible bugs in the physics?

The project is copied to a temporary directory; each mutant (one or more textual replacements
of exact source lines, planted together) is written into the copy, the engine-free suite is
run there (``python -m pytest -q -x -m 'not dem' -p no:cacheprovider``, with a timeout), and
the original file is put back. A mutant survives when the suite still passes. Mutations are
found by their text anywhere in the project's sources (not tests/ or tools/), so code that has
moved between files is still found; a replacement whose text is not there exactly once makes
the mutant STALE (update the list). Exit status: 0 when every mutant was killed, 1 otherwise.

    python tools/mutation_check.py                 # all mutants (about 15 minutes on 2 cores)
    python tools/mutation_check.py --only coulomb  # those whose name contains 'coulomb'
    python tools/mutation_check.py --list
    python tools/mutation_check.py --only operators tests/test_kinematics.py  # one file's reach
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("linmodel", "comparisons", "dem_reference")  # where mutations may be planted
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv", ".cache", ".pytest_cache", "__pycache__", "*.pyc",
                                     "reports", "runs", "*.egg-info")


@dataclass(frozen=True)
class Mutant:
    name: str
    edits: tuple  # ((old, new), ...): each old must occur exactly once in the sources

    @classmethod
    def one(cls, name, old, new):
        return cls(name, ((old, new),))


M = Mutant.one
MUTANTS = [
    # --- contact operators (eqs. (5)-(7)), walls, gravity ------------------------------------------
    M("operators: rotation term of T with the wrong sign",
      "    ph = np.where(eta, 0.5, -0.5)", "    ph = np.where(eta, -0.5, 0.5)"),
    M("operators: lever arm 2a instead of a", "    ph = np.where(eta, 0.5, -0.5)", "    ph = np.where(eta, 1.0, -1.0)"),
    M("operators: lever arm a/2", "    ph = np.where(eta, 0.5, -0.5)", "    ph = np.where(eta, 0.25, -0.25)"),
    M("operators: cos and sin swapped in T",
      "    c, s = np.cos(alpha0_rad), np.sin(alpha0_rad)\n    rows = np.arange(nc)",
      "    s, c = np.cos(alpha0_rad), np.sin(alpha0_rad)\n    rows = np.arange(nc)"),
    M("operators: -cos/sin and +cos/sin terms of T swapped",
      "np.full(nc, -c / s), np.full(nc, c / s)", "np.full(nc, c / s), np.full(nc, -c / s)"),
    M("operators: N of every contact from the other coordinate",
      "    col_hi = np.where(eta, V2, U2)\n    col_lo = np.where(eta, V1, U1)",
      "    col_hi = np.where(eta, U2, V2)\n    col_lo = np.where(eta, U1, V1)"),
    M("operators: slip enters T with the other sign on each direction",
      "    sgn = np.where(eta, 1.0, -1.0)\n    return BN, BT, sgn", "    sgn = np.where(eta, -1.0, 1.0)\n    return BN, BT, sgn"),
    M("operators: sliding wall along the wall with sin for cos", "            vals += [1.0, c]", "            vals += [1.0, s]"),
    M("operators: wall pushed by -theta i cos(a0) instead of sin(a0)",
      "            w[o_idx] = -s * (i if on_xi else j)", "            w[o_idx] = -c * (i if on_xi else j)"),
    M("operators: elastic wall normal with +cos",
      "    data = np.r_[np.full(lat.L, 1 / s), np.full(lat.L, -c / s),",
      "    data = np.r_[np.full(lat.L, 1 / s), np.full(lat.L, c / s),"),
    M("operators: g_xi and g_eta swapped in the gravitational energy",
      "    G[:n] = scene.g_xi\n    G[n : 2 * n] = scene.g_eta", "    G[:n] = scene.g_eta\n    G[n : 2 * n] = scene.g_xi"),
    Mutant("scene: g_xi and g_eta swapped", (
        ("        return math.sin(self.a0 / 2 - math.radians(self.phig)) / math.sin(self.a0)",
         "        return math.sin(self.a0 / 2 + math.radians(self.phig)) / math.sin(self.a0)"),
        ("        return math.sin(self.a0 / 2 + math.radians(self.phig)) / math.sin(self.a0)",
         "        return math.sin(self.a0 / 2 - math.radians(self.phig)) / math.sin(self.a0)"))),
    M("scene: Cartesian gravity tilted the wrong way",
      "        ang = self.a0 / 2 + math.radians(self.phig)", "        ang = self.a0 / 2 - math.radians(self.phig)"),
    M("equilibrium: Psi0 with the wrong sign", "    Psi0 = -ops.sgn * (ops.BT @ q0)", "    Psi0 = ops.sgn * (ops.BT @ q0)"),
    # --- Coulomb (eq. (14)) and the onset ----------------------------------------------------------
    M("coulomb: slip update overshoots by 10%",
      "    return loc, T_new, sgn[loc] * (T_new - T[loc])", "    return loc, T_new, 1.1 * sgn[loc] * (T_new - T[loc])"),
    M("coulomb: slip moves T the wrong way",
      "    return loc, T_new, sgn[loc] * (T_new - T[loc])", "    return loc, T_new, sgn[loc] * (T[loc] - T_new)"),
    M("coulomb: T put on the limit with the wrong sign",
      "    T_new = np.copysign(lim[loc], T[loc])", "    T_new = np.copysign(lim[loc], -T[loc])"),
    M("coulomb: contacts in tension keep a limit |mu N|",
      "    return np.maximum(-mu * N, 0.0) / kt", "    return np.abs(mu * N) / kt"),
    M("coulomb: closed-form onset with the wrong sign of the N slope",
      "    slope = kt * np.abs(T1) + mu * N1", "    slope = kt * np.abs(T1) - mu * N1"),
    M("coulomb: closed-form onset without mu",
      "        th = np.where(slope > noise, -mu * N0 / slope, np.inf)", "        th = np.where(slope > noise, -N0 / slope, np.inf)"),
    M("coulomb: onset from history extrapolated from the wrong row",
      "    est = th[k - 1] + (1 - r[k - 1]) / slope", "    est = th[k - 2] + (1 - r[k - 1]) / slope"),
    M("coulomb: ratio 0 for a sheared contact without a limit",
      "np.where(t > 0, np.inf, 0.0)", "np.where(t > 0, 0.0, 0.0)"),
    # --- the fast stepper's certificate ----------------------------------------------------------
    M("stepper: certificate switched off",
      "        if bad.any():\n            return False, None, bad", "        if False:\n            return False, None, bad"),
    Mutant("stepper: certificate switched off, sloppy safety factor 1", (
        ("        if bad.any():\n            return False, None, bad", "        if False:\n            return False, None, bad"),
        ("sync_every: int = 200, safety: float = 3.0", "sync_every: int = 200, safety: float = 1.0"))),
    M("stepper: certificate ignores the drift of the interval",
      "    bad = ~cand & (m_start - drift - use_slip < 0)", "    bad = ~cand & (m_start - use_slip < 0)"),
    M("stepper: certificate counts half the slip bound",
      "    bad = ~cand & (m_start - drift - use_slip < 0)", "    bad = ~cand & (m_start - drift - 0.5 * use_slip < 0)"),
    M("stepper: exact slip bound without the T rows",
      " + kt * (np.abs(cache.gather(R + nc, ps)) @ a)", ""),
    M("stepper: response columns without the direct sgn Psi term",
      "        block[nc + new, np.arange(new.size)] += ops.sgn[new]", "        block[nc + new, np.arange(new.size)] -= ops.sgn[new]"),
    # --- observables: particle stress, phi_c, wall reactions and torques ------------------------------
    M("observables: stress branch vector of length 2a instead of a",
      '    contrib = np.einsum("ca,cb->cab", f, 0.5 * dirn)', '    contrib = np.einsum("ca,cb->cab", f, dirn)'),
    M("observables: stress tensor transposed (branch (x) force)",
      '    contrib = np.einsum("ca,cb->cab", f, 0.5 * dirn)', '    contrib = np.einsum("ca,cb->cba", f, 0.5 * dirn)'),
    M("observables: stress without the tangential forces",
      "    f = N[:, None] * dirn + sc.kt * T[:, None] * perp  # force on the lower site",
      "    f = N[:, None] * dirn  # force on the lower site"),
    M("observables: stress without the wall reactions",
      "    S[xw] += Rx[:, None, None] * np.einsum(\"a,b->ab\", xp, -0.5 * xp)", "    pass"),
    M("observables: phi_c from sqrt(det) without the factor 2",
      "        c = np.where(det > 0, 2 * np.sqrt(np.maximum(det, 0)) / tr, 0.0)",
      "        c = np.where(det > 0, np.sqrt(np.maximum(det, 0)) / tr, 0.0)"),
    M("observables: phi_c from the full tensor, antisymmetric part kept",
      "    s = 0.5 * (S + np.swapaxes(S, 1, 2))", "    s = S"),
    M("equilibrium: wall reaction without gravity", "    Fx, Fy = F[:n] + gx, F[n:] + gy", "    Fx, Fy = F[:n], F[n:]"),
    M("equilibrium: wall reactions with the wrong sign",
      "    Rx = -(Fx[xw] * xp[0] + Fy[xw] * xp[1])", "    Rx = (Fx[xw] * xp[0] + Fy[xw] * xp[1])"),
    M("equilibrium: wall torque with lever i + 1", "    idx = np.arange(ops.lat.L)\n", "    idx = np.arange(ops.lat.L) + 1.0\n"),
    M("equilibrium: wall torque from the standing wall",
      '    R = Rx if ops.scene.rotating == "xi" else Re', '    R = Re if ops.scene.rotating == "xi" else Rx'),
    M("equilibrium: tangential force on the upper site not reversed",
      "        for site, sign in ((lat.c1, 1.0), (lat.c2, -1.0)):", "        for site, sign in ((lat.c1, 1.0), (lat.c2, 1.0)):"),
    M("frames: DEM torque lever along the wall normal instead of its tangent",
      "        lever = (c[turning, 9:11] - g.pivot) @ t_w", "        lever = (c[turning, 9:11] - g.pivot) @ n_w"),
    M("frames: DEM row torque without gravity",
      "        F = np.tile(self.grav, (self.n, 1))", "        F = np.zeros((self.n, 2))"),
    M("frames: DEM row torque with the force on the wrong disk",
      "        np.add.at(F, k2, f2)\n        np.add.at(F, k1, -f2)", "        np.add.at(F, k1, f2)\n        np.add.at(F, k2, -f2)"),
    # --- DEM-to-model mapping ---------------------------------------------------------------------
    M("mapping: N with the wrong sign", '    N = -c["Fn"].to_numpy()', '    N = c["Fn"].to_numpy()'),
    M("mapping: T without the division by k_t",
      '    T = c["Ft"].to_numpy() / ops.scene.kt', '    T = c["Ft"].to_numpy()'),
    M("mapping: V with cos and sin swapped",
      "    return d[:, 0], np.cos(alpha0_rad) * d[:, 0] + np.sin(alpha0_rad) * d[:, 1]", "    return d[:, 0], np.sin(alpha0_rad) * d[:, 0] + np.cos(alpha0_rad) * d[:, 1]"),
    M("mapping: slip with the wrong sign", "    dPsi = ops.sgn * (T - ops.BT @ q)", "    dPsi = ops.sgn * (ops.BT @ q - T)"),
    # --- measures ---------------------------------------------------------------------------------
    M("measures: Jaccard over the smaller set", "    u = (a | b).sum()", "    u = min(a.sum(), b.sum())"),
    M("measures: zone axis from the smallest eigenvalue", "        axis = vec[:, -1]", "        axis = vec[:, 0]"),
    M("measures: zone angle in the orthogonalized display",
      "    X = contact_midpoints(lat, alpha0_rad)", "    X = contact_midpoints(lat, np.pi / 2)"),
    M("measures: zone angle to xi instead of eta",
      "    e = np.array([np.cos(alpha0_rad), np.sin(alpha0_rad)])", "    e = np.array([1.0, 0.0])"),
    M("measures: zone angles averaged without weights",
      "    return out, float((W * A).sum() / W.sum())", "    return out, float(A.mean())"),
    M("measures: total slip with signs", "    d = np.abs(np.asarray(dPsi, float))\n    return np.where(",
      "    d = np.asarray(dPsi, float)\n    return np.where("),
    M("measures: eta share from the xi contacts", "float(d[lat.is_eta].sum() / tot)", "float(d[~lat.is_eta].sum() / tot)"),
    M("measures: zone depth of the shallowest contact",
      "    return int(d.max()) if d.size else -1", "    return int(d.min()) if d.size else -1"),
    M("measures: slip scale from g_xi", "    return scene.mu * scene.g_eta / scene.kt if scene.mu > 0 else 1.0",
      "    return scene.mu * scene.g_xi / scene.kt if scene.mu > 0 else 1.0"),
]


def source_files(root: Path):
    for top in SOURCES:
        yield from sorted((root / top).rglob("*.py"))


def locate(root: Path, mutant: Mutant):
    """``{path: [(start, end, new), ...]}`` for the mutant's edits, or a reason it is stale."""
    texts = {p: p.read_text() for p in source_files(root)}
    plan: dict = {}
    for old, new in mutant.edits:
        hits = [(p, m.start()) for p, t in texts.items() for m in re.finditer(re.escape(old), t)]
        if len(hits) != 1:
            where = ", ".join(sorted({str(p.relative_to(root)) for p, _ in hits})) or "nowhere"
            return None, f"{len(hits)} matches ({where}) of {old.strip()[:60]!r}"
        p, start = hits[0]
        plan.setdefault(p, []).append((start, start + len(old), new))
    for p, spans in plan.items():
        spans.sort()
        if any(a[1] > b[0] for a, b in zip(spans, spans[1:])):
            return None, f"overlapping edits in {p.relative_to(root)}"
    return plan, None


def mutated(text: str, spans) -> str:
    out, pos = [], 0
    for start, end, new in spans:
        out += [text[pos:start], new]
        pos = end
    return "".join(out + [text[pos:]])


def run_suite(copy: Path, python: str, timeout: float, tests=()):
    """``(passed, first failure or None, seconds)``; a timeout counts as a failure."""
    cmd = [python, "-m", "pytest", "-q", "-x", "-m", "not dem", "-p", "no:cacheprovider", *tests]
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=copy, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)  # the suite's own process group, started just above
        p.communicate()
        return False, f"timeout after {timeout:.0f} s", time.perf_counter() - t0
    dt = time.perf_counter() - t0
    if p.returncode == 0:
        return True, None, dt
    m = re.search(r"^(?:FAILED|ERROR) (\S+)", out, re.M)
    return False, (m[1] if m else f"exit {p.returncode}: {out.strip().splitlines()[-1] if out.strip() else ''}"), dt


def check_imports(copy: Path, python: str):
    """The copy, not an installed checkout, must be what the suite imports."""
    probe = "import linmodel, comparisons, dem_reference as d; print(linmodel.__file__, comparisons.__file__, d.__file__)"
    out = subprocess.run([python, "-c", probe], cwd=copy, capture_output=True, text=True, check=True).stdout.split()
    bad = [f for f in out if not Path(f).resolve().is_relative_to(copy.resolve())]
    if bad:
        sys.exit(f"the copy imports {bad} instead of its own packages; run with a python whose path puts cwd first")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="", help="run the mutants whose name contains this text")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per suite run (default 600)")
    ap.add_argument("--python", default=sys.executable, help="interpreter with the test dependencies")
    ap.add_argument("--list", action="store_true", help="list the mutants and whether they apply, and stop")
    ap.add_argument("tests", nargs="*", help="test files or node ids to run instead of the whole engine-free suite")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if args.only in m.name]
    if args.list:
        for m in chosen:
            _, why = locate(ROOT, m)
            print(f"{'STALE (' + why + ')' if why else 'ok':<12} {m.name}")
        return 0
    with tempfile.TemporaryDirectory(prefix="mutation_check_") as tmp:
        copy = Path(tmp) / "project"
        shutil.copytree(ROOT, copy, ignore=COPY_IGNORE)
        check_imports(copy, args.python)
        ok, fail, dt = run_suite(copy, args.python, args.timeout, args.tests)
        if not ok:
            sys.exit(f"the unmutated suite fails in the copy ({fail}); fix that first")
        print(f"unmutated {'tests' if args.tests else 'suite'} pass in {dt:.0f} s; {len(chosen)} mutants", flush=True)
        rows = []
        for m in chosen:
            plan, why = locate(copy, m)
            if plan is None:
                rows.append((m.name, "STALE", why, 0.0))
            else:
                originals = {p: p.read_text() for p in plan}
                try:
                    for p, spans in plan.items():
                        p.write_text(mutated(originals[p], spans))
                    passed, fail, dt = run_suite(copy, args.python, args.timeout, args.tests)
                finally:
                    for p, t in originals.items():
                        p.write_text(t)
                rows.append((m.name, "SURVIVED" if passed else "killed", fail or "", dt))
            print(f"{rows[-1][1]:<9} {rows[-1][3]:5.0f} s  {m.name}  {rows[-1][2]}", flush=True)
    w = max(len(r[0]) for r in rows)
    print(f"\n| {'mutant':<{w}} | result   | killed by |\n|{'-' * (w + 2)}|----------|-----------|")
    for name, res, by, _ in rows:
        print(f"| {name:<{w}} | {res:<8} | {by} |")
    bad = [r for r in rows if r[1] != "killed"]
    print(f"\n{len(rows) - len(bad)} of {len(rows)} killed" + (f"; not killed: {', '.join(r[0] for r in bad)}" if bad else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
