"""An output folder that loses nothing: checked before any work, never mixed with a user's files,
locked against a second run, every file and snapshot folder whole or absent, the leftovers of a
killed run cleaned by the next one.

The folder records what the project wrote in it (``.kitsunezaki-output.json``); a rerun of the
same tool replaces exactly those files, ``overwrite=True`` lets a run write into a folder that
holds other files (still deleting only what the project wrote), and anything else is refused.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from . import infra
from .scene import SceneError

MARKER = ".kitsunezaki-output.json"
LOCK = ".kitsunezaki-output.lock"
TMP_PREFIX = ".tmp-"  # snapshot folders being written; renamed into place when complete


class OutputError(SceneError):
    """An output folder that cannot be used (a file, not writable, someone else's, in use)."""


def check_place(out) -> Path:
    """The folder's path if it could be created and written, else OutputError (nothing is created)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"out {out} exists and is not a folder")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"out {out}: {probe} is not a folder")
    try:  # permissions alone do not tell (root, read-only mounts, /proc): try, and leave nothing
        os.rmdir(tempfile.mkdtemp(dir=probe, prefix=".kitsunezaki-probe-"))
    except OSError as e:
        raise OutputError(f"out {out}: cannot write into {probe} ({e.strerror})") from None
    return out


def _own_files(out: Path) -> tuple[str | None, list]:
    try:
        rec = json.loads((out / MARKER).read_text())
        return rec.get("tool"), list(rec.get("files", []))
    except (OSError, ValueError, AttributeError):
        return None, []


def _is_leftover(name: str) -> bool:
    return name.startswith(TMP_PREFIX) or name.endswith(".part")


class OutputFolder:
    """``with OutputFolder(out, tool) as o:`` ... ``o.path``, ``o.record(name)``, ``o.folder(name)``."""

    def __init__(self, out, tool: str, overwrite: bool = False, keep=()):
        self.path = check_place(out)
        self.tool = tool
        self.overwrite = overwrite
        self.keep = set(keep)  # the project's own entries that outlive a rerun (a cache)
        self._lock = None
        self.files: list[str] = []
        if self.path.is_dir():
            self._check_contents()

    def _check_contents(self):
        tool, own = _own_files(self.path)
        own_top = {Path(f).parts[0] for f in own}
        others = [p.name for p in self.path.iterdir()
                  if p.name not in (MARKER, LOCK) and not _is_leftover(p.name) and p.name not in own_top
                  and not (tool == self.tool and p.name in self.keep)]
        if others and not self.overwrite:
            shown = ", ".join(sorted(others)[:5]) + (" ..." if len(others) > 5 else "")
            raise OutputError(f"out {self.path} holds files this project did not write ({shown}); choose an "
                              "empty or new folder, or pass overwrite (the project then deletes only its own files)")
        if tool is not None and tool != self.tool and own and not self.overwrite:
            raise OutputError(f"out {self.path} holds the output of {tool!r}, not of {self.tool!r}; choose another "
                              "folder or pass overwrite")

    def __enter__(self):
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"out {self.path}: {e.strerror}") from None
        fd = os.open(self.path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(f"out {self.path} is in use by another run") from None
        self._lock = fd
        # the lock is ours: leftovers of a killed run and the previous run's files go
        for p in self.path.iterdir():
            if _is_leftover(p.name):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        _, own = _own_files(self.path)
        for name in own:
            if name in self.keep:
                continue
            p = self.path / name
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            elif p.exists():
                p.unlink()
        self._save_marker()
        return self

    def __exit__(self, *exc):
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            os.close(self._lock)
            self._lock = None
        return False

    def _save_marker(self):
        data = json.dumps({"tool": self.tool, "files": sorted(set(self.files))}, indent=1).encode()
        infra.write_bytes(self.path / MARKER, data)  # whole or not at all, even on a full disk

    def record(self, name: str) -> Path:
        """Note that the project writes ``name`` (relative to the folder) before writing it."""
        top = Path(name).parts[0]
        if top not in self.files:
            self.files.append(top)
            self._save_marker()
        return self.path / name

    @contextmanager
    def folder(self, name: str):
        """A sub-folder that appears whole or not at all: written as ``.tmp-name``, then renamed."""
        self.record(name)
        tmp = self.path / (TMP_PREFIX + name)
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        final = self.path / name
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
