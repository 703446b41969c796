"""One cache for everything the project computes once and reuses: DEM results, model runs,
round-off ensembles, a sweep's tasks.

An entry is a folder named by a key of everything that determines its content. It holds its
files and ``manifest.json``: the size and SHA-256 of every file, written last. An entry is
reused only if the manifest is there, lists exactly the files that are there, and every one
matches; anything else (an edited, truncated or missing file, an extra one, an emptied manifest,
a file where the folder should be) is damaged, and is rebuilt with one line saying why. An entry
is built in a folder of its own beside it and renamed into place when complete, so a reader never
sees half an entry and a damaged entry is replaced only by a complete one.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

from . import infra
from .outdir import file_digest

MANIFEST = "manifest.json"
BUILDING = ".kitsunezaki-building-"  # an entry being built, followed by the builder's process id


def entry_files(entry: Path) -> list:
    """The entry's files (relative, sorted), its manifest and the project's temporaries left out."""
    return sorted(str(p.relative_to(entry)) for p in entry.rglob("*")
                  if p.is_file() and p.name != MANIFEST and not p.name.startswith(infra.TEMP_PREFIX))


def write_manifest(entry: Path):
    """Size and hash of every file of the entry; written last, it marks the entry complete."""
    entry = Path(entry)
    infra.write_json(entry / MANIFEST, {name: dict(size=(entry / name).stat().st_size, sha256=file_digest(entry / name))
                                        for name in entry_files(entry)}, indent=1, fsync=True)


def damage(entry: Path, strict: bool = True) -> str | None:
    """None if ``entry`` is complete and intact, else what is wrong with it (one phrase).
    ``strict``: the manifest must list exactly the files there (a cache entry); otherwise files
    beside the listed ones are allowed (a copy of a result in a folder of the user's)."""
    entry = Path(entry)
    if not entry.exists():
        return "missing"
    if not entry.is_dir():
        return f"{entry} is not a folder"
    try:
        listed = json.loads((entry / MANIFEST).read_text())
    except FileNotFoundError:
        return "no manifest (the run that made it did not finish)"
    except (OSError, ValueError) as e:
        return f"its manifest is unreadable ({e})"
    if not isinstance(listed, dict) or not listed:
        return "its manifest lists no files"
    have = entry_files(entry)
    if not strict:
        have = sorted(set(have) & set(listed)) if set(listed) <= set(have) else have
    if sorted(listed) != have:
        extra, gone = sorted(set(have) - set(listed)), sorted(set(listed) - set(have))
        return f"its files are not the manifest's (missing {gone[:3]}, not listed {extra[:3]})"
    for name, e in listed.items():
        f = entry / name
        try:
            if f.stat().st_size != e["size"]:
                return f"{name} has {f.stat().st_size} bytes, the manifest says {e['size']}"
            if file_digest(f) != e["sha256"]:
                return f"{name} does not match its hash in the manifest"
        except (OSError, KeyError, TypeError) as err:
            return f"{name}: {err}"
    return None


def _say(label: str, msg: str):
    print(f"[{label}] {msg}", file=sys.stderr, flush=True)


def lookup(entry: Path, label: str = "cache", quiet: bool = False) -> Path | None:
    """``entry`` if it can be reused; None if it must be (re)built, saying so in one line when
    something was there but damaged."""
    entry = Path(entry)
    why = damage(entry)
    if why is None:
        if not quiet:
            _say(label, f"cached: {entry}")
        return entry
    if why != "missing":
        _say(label, f"cached entry {entry.name} is damaged ({why}): rebuilding it")
    return None


def _alive(pid: str) -> bool:
    return pid.isdigit() and Path(f"/proc/{pid}").exists()


def remove_dead_builds(root: Path):
    """Every unfinished build below ``root`` whose builder is gone (a killed sweep's workers)."""
    root = Path(root)
    if root.is_dir():
        for stale in root.rglob(BUILDING + "*"):
            if stale.is_dir() and not _alive(stale.name.rsplit("-", 1)[-1]):
                shutil.rmtree(stale, ignore_errors=True)


def build(entry: Path, make, label: str = "cache") -> Path:
    """Build ``entry`` with ``make(work)`` (which writes the entry's files into the folder
    ``work``), add its manifest and put it in place of whatever stood there (a damaged entry,
    a file). Builds left by dead processes are removed; a build of this entry finished by another
    process meanwhile is kept and this one discarded."""
    entry = Path(entry)
    entry.parent.mkdir(parents=True, exist_ok=True)
    for stale in entry.parent.glob(BUILDING + entry.name + "-*"):
        if not _alive(stale.name.rsplit("-", 1)[-1]):
            shutil.rmtree(stale, ignore_errors=True)
    work = entry.parent / f"{BUILDING}{entry.name}-{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        make(work)
        write_manifest(work)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    if damage(entry) is None:  # finished meanwhile by another process (a retried task)
        shutil.rmtree(work, ignore_errors=True)
        return entry
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry)
    elif os.path.lexists(entry):
        entry.unlink()
    os.replace(work, entry)
    return entry


def get(entry: Path, make, label: str = "cache", quiet: bool = False) -> tuple[Path, bool]:
    """``(entry, reused)``: the intact entry, or a new one built by ``make``."""
    found = lookup(entry, label, quiet)
    if found is not None:
        return found, True
    return build(entry, make, label), False
