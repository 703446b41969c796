"""The lock of exact versions (``requirements-lock.txt``): what moved against an environment,
and writing a new one from it.

    python tools/lockfile.py diff requirements-lock.txt FREEZE   # what the newest versions move
    python tools/lockfile.py write requirements-lock.txt FREEZE  # the lock from a tested environment
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

HEADER_RE = re.compile(r"^#")
# pins of the optional extra (make setup-cholmod) and its build: the newest-versions environment
# does not install them (it needs Debian's SuiteSparse headers), so a new lock keeps the old pins
OPTIONAL = ("cython", "scikit-sparse")


def parse(text: str) -> dict:
    """``name -> version`` of ``name==version`` lines (names folded as pip folds them)."""
    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, ver = line.split("==", 1)
            out[re.sub(r"[-_.]+", "-", name).lower()] = ver.strip()
    return out


def moved(lock: dict, env: dict) -> list:
    return [(k, lock.get(k), env.get(k)) for k in sorted(set(lock) | set(env)) if lock.get(k) != env.get(k)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=("diff", "write"))
    ap.add_argument("lock", type=Path)
    ap.add_argument("freeze", type=Path, help="pip freeze --exclude-editable of the environment")
    a = ap.parse_args(argv)
    lock_text, env_text = a.lock.read_text(), a.freeze.read_text()
    lock, env = parse(lock_text), parse(env_text)
    tools = {k: lock[k] for k in ("pip", "setuptools") if k in lock}  # the installer's own, not frozen
    rows = [r for r in moved(lock, {**tools, **env}) if (r[0] not in tools and r[0] not in OPTIONAL) or r[2] is not None]
    if a.action == "diff":
        print("the newest versions against the lock:" if rows else "the newest versions are the lock's")
        for name, old, new in rows:
            print(f"  {name}: {old or '(not in the lock)'} -> {new or '(gone)'}")
        return 0
    header = [ln for ln in lock_text.splitlines() if HEADER_RE.match(ln)]
    absent = set(OPTIONAL) - set(env)
    kept = [ln.strip() for ln in lock_text.splitlines() if not ln.startswith("#") and set(parse(ln)) & absent]
    body = [f"{k}=={v}" for k, v in tools.items()] + sorted([ln.strip() for ln in env_text.splitlines()
                                                             if "==" in ln and not ln.startswith("#")] + kept,
                                                            key=str.lower)
    a.lock.write_text("\n".join(header + body) + "\n")
    print(f"wrote {a.lock}: {len(rows)} versions moved")
    return 0


if __name__ == "__main__":
    sys.exit(main())
