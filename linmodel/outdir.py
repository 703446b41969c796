"""An output folder that loses nothing and never touches a user's file: checked before any work,
locked against a second run, every file and snapshot folder whole or absent.

The folder keeps a record of what the project wrote in it (``.kitsunezaki-output.json``): each
file's path and the SHA-256 of every version the project wrote there. The project deletes or
replaces a file only if the record proves it wrote it (its content hashes to a recorded version);
anything else, a file of the user's or one the user edited, is left alone, and a run that would
have to replace it refuses, naming it. Its own temporary files carry the prefix ``.kitsunezaki-``;
nothing else is ever taken for a leftover. The record is validated before it is acted on: a path
outside the folder, absolute or with ``..`` makes it unusable, and then nothing is deleted.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path, PurePosixPath

from . import infra
from .scene import SceneError

MARKER = ".kitsunezaki-output.json"
LOCK = ".kitsunezaki-output.lock"
TMP_PREFIX = ".kitsunezaki-tmp-"  # snapshot folders being written; renamed into place when complete
PROJECT_PREFIX = ".kitsunezaki-"  # the project's own bookkeeping and temporary files
FORMAT = 2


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


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def safe_relative(name: str) -> str:
    """``name`` as a clean relative path inside a folder, else ValueError (absolute, ``..``, empty)."""
    p = PurePosixPath(str(name))
    if p.is_absolute() or not p.parts or any(part in ("..", "") for part in p.parts) or "\\" in str(name):
        raise ValueError(f"{name!r} is not a path inside the folder")
    return str(p)


def read_record(out: Path) -> dict:
    """The folder's record as ``{"tool", "files": {path: [sha256, ...]}, "dirs": [...]}``; an empty
    record where there is none. OutputError for a record that is unreadable or names a path
    outside the folder (it was damaged or edited: acting on it could delete anything)."""
    empty = dict(tool=None, files={}, dirs=[], pending=[])
    path = out / MARKER
    if not path.exists():
        return empty
    try:
        rec = json.loads(path.read_text())
        if not isinstance(rec, dict):
            raise ValueError("not a JSON object")
        if rec.get("format") != FORMAT:  # an older project's record: names only, no proof of content
            return dict(empty, tool=rec.get("tool"))
        files = {safe_relative(k): [str(h) for h in v] for k, v in dict(rec.get("files", {})).items()}
        dirs = [safe_relative(d) for d in rec.get("dirs", [])]
        # files a killed run had recorded and was writing (atomically: each is whole), not yet hashed
        pending = [safe_relative(f) for f in rec.get("pending", [])]
        root = out.resolve()
        for name in list(files) + dirs + pending:
            target = (out / name).resolve()
            if root != target and root not in target.parents:
                raise ValueError(f"{name!r} leads outside the folder")
        return dict(tool=rec.get("tool"), files=files, dirs=dirs, pending=pending)
    except (OSError, ValueError, TypeError, AttributeError) as e:
        raise OutputError(f"out {out}: its record {MARKER} is damaged or was edited ({e}); nothing was deleted. "
                          f"Remove {MARKER} if nothing in the folder is the project's to replace") from None


def _is_leftover(name: str) -> bool:
    return name.startswith(PROJECT_PREFIX) and name not in (MARKER, LOCK)


class OutputFolder:
    """``with OutputFolder(out, tool) as o:`` ... ``o.path``, ``o.record(name)``, ``o.folder(name)``.

    ``record(name)`` before writing a file or a directory the project manages itself (a cache);
    ``folder(name)`` for a sub-folder that appears whole. ``outputs``: names the run will write,
    checked before any work."""

    def __init__(self, out, tool: str, overwrite: bool = False, keep=(), outputs=()):
        self.path = check_place(out)
        self.tool = tool
        self.overwrite = overwrite
        self.keep = set(keep)  # the project's own directories that outlive a rerun (a cache)
        self._lock = None
        self.rec = dict(tool=tool, files={}, dirs=[], pending=[])
        self.pending: list[str] = []
        if self.path.is_dir():
            self.rec = read_record(self.path)
            self._check_contents(outputs)

    # --- what is whose ---------------------------------------------------------------------------
    def _own_file(self, rel: str) -> bool:
        p = self.path / rel
        if not p.is_file() or p.is_symlink():
            return False
        return rel in self.rec["pending"] or file_digest(p) in self.rec["files"].get(rel, ())

    def _foreign(self, rel: str) -> list:
        """The paths at or under ``rel`` that the record does not prove to be the project's."""
        p = self.path / rel
        if not os.path.lexists(p) or rel in self.pending:  # this run's own, written since it recorded it
            return []
        if rel in self.rec["dirs"] and p.is_dir() and not p.is_symlink():
            return []
        if p.is_dir() and not p.is_symlink():
            return [q for c in sorted(p.iterdir()) for q in self._foreign(str(PurePosixPath(rel) / c.name))]
        return [] if self._own_file(rel) else [rel]

    def _check_contents(self, outputs):
        tool = self.rec["tool"]
        own_top = ({PurePosixPath(f).parts[0] for f in list(self.rec["files"]) + self.rec["pending"]}
                   | set(self.rec["dirs"]))
        others = [p.name for p in self.path.iterdir()
                  if p.name not in (MARKER, LOCK) and not _is_leftover(p.name) and p.name not in own_top]
        if others and not self.overwrite:
            shown = ", ".join(sorted(others)[:5]) + (" ..." if len(others) > 5 else "")
            raise OutputError(f"out {self.path} holds files this project did not write ({shown}); choose an "
                              "empty or new folder, or pass overwrite (the project then replaces only its own files)")
        if tool is not None and tool != self.tool and own_top and not self.overwrite:
            raise OutputError(f"out {self.path} holds the output of {tool!r}, not of {self.tool!r}; choose another "
                              "folder or pass overwrite")
        blocked = [q for name in outputs for q in self._foreign(safe_relative(name))]
        if blocked:
            self._refuse(blocked)

    def _refuse(self, blocked):
        shown = ", ".join(blocked[:5]) + (" ..." if len(blocked) > 5 else "")
        raise OutputError(f"out {self.path}: {shown} stand{'s' if len(blocked) == 1 else ''} where this run writes "
                          "its output and the project did not write (or you changed) them; move them away or "
                          "choose another folder (nothing was changed)")

    # --- the run --------------------------------------------------------------------------------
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
        # the lock is ours: the project's temporary files go now, the previous run's own files
        # with the first new output (a run that fails before writing anything keeps them all)
        for p in self.path.iterdir():
            if _is_leftover(p.name):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() and not p.is_symlink() else p.unlink(missing_ok=True)
        self._cleaned = False
        self._save()
        return self

    def _clean(self):
        if self._cleaned:
            return
        self._cleaned = True
        for rel in sorted(set(self.rec["files"]) | set(self.rec["pending"]), key=lambda r: -len(PurePosixPath(r).parts)):
            if PurePosixPath(rel).parts[0] in self.keep:
                continue
            if self._own_file(rel):
                (self.path / rel).unlink()
                self._prune(rel)
        self.rec["files"] = {k: v for k, v in self.rec["files"].items()
                             if PurePosixPath(k).parts[0] in self.keep or os.path.lexists(self.path / k)}
        self.rec["pending"] = []
        self.rec["tool"] = self.tool
        self._save()

    def _prune(self, rel: str):
        """Remove the now empty folders above a deleted file of ours (never a folder with anything in it)."""
        parent = (self.path / rel).parent
        while parent != self.path:
            try:
                parent.rmdir()
            except OSError:
                return
            parent = parent.parent

    def __exit__(self, *exc):
        if self._lock is not None:
            self._settle()
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            os.close(self._lock)
            self._lock = None
        return False

    def _settle(self):
        """Hash the files recorded before they were written (they are on disk now)."""
        for rel in self.pending:
            p = self.path / rel
            if p.is_file():
                h = file_digest(p)
                versions = self.rec["files"].setdefault(rel, [])
                if h not in versions:
                    versions.append(h)
        self.pending = []
        self._save()

    def _save(self):
        data = dict(format=FORMAT, tool=self.tool, files=dict(sorted(self.rec["files"].items())),
                    dirs=sorted(set(self.rec["dirs"])), pending=sorted(self.pending))
        infra.write_json(self.path / MARKER, data, indent=1)

    def record(self, name: str) -> Path:
        """Note that the project writes ``name`` (a file, or a directory it manages) before writing
        it; OutputError if a file that is not the project's stands there."""
        rel = safe_relative(name)
        blocked = self._foreign(rel)
        if blocked:
            self._refuse(blocked)
        self._clean()
        self._settle()
        if rel not in self.pending:
            self.pending.append(rel)
        self._save()
        return self.path / rel

    def record_dir(self, name: str) -> Path:
        """A directory the project manages itself (a cache, folders of nested runs): never deleted
        by a rerun; what is inside has its own record or manifest."""
        rel = safe_relative(name)
        self._clean()
        if rel not in self.rec["dirs"]:
            self.rec["dirs"].append(rel)
            self._save()
        return self.path / rel

    @contextmanager
    def folder(self, name: str):
        """A sub-folder that appears whole or not at all: written under a temporary name, then
        put in place of the project's earlier one (refused if it holds a file of the user's)."""
        rel = safe_relative(name)
        blocked = self._foreign(rel)
        if blocked:
            self._refuse(blocked)
        self._clean()
        tmp = self.path / (TMP_PREFIX + rel.replace("/", "-"))
        # a Ctrl-C (or a SIGTERM Python handles) while the folder is written and put in place waits
        # until it is in place: otherwise one between the writing and the rename left the temporary
        # folder behind, or the earlier folder removed and the new one not yet in its place
        with _interrupts_held():
            try:
                if tmp.exists():
                    shutil.rmtree(tmp)
                tmp.mkdir(parents=True)
                yield tmp
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            for f in sorted(q for q in tmp.rglob("*") if q.is_file()):
                self.rec["files"].setdefault(str(PurePosixPath(rel) / f.relative_to(tmp).as_posix()), []).append(
                    file_digest(f))
            self._save()  # the new files' hashes first: a kill from here on leaves nothing unproven
            final = self.path / rel
            if final.exists():
                shutil.rmtree(final)
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, final)


@contextmanager
def _interrupts_held():
    """SIGINT and SIGTERM, where Python handles them, held until the block ends and then handled
    as they would have been; a second one while held is handled at once (a user who presses
    Ctrl-C again does not wait). Only the main thread receives them: elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held, previous = [], {}

    def hold(signum, frame):
        if held:  # the second: as it would have been handled
            previous[signum](signum, frame)
        held.append((signum, frame))

    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if callable(handler):  # Python's KeyboardInterrupt or the program's own; not SIG_DFL/SIG_IGN
            previous[sig] = handler
            signal.signal(sig, hold)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if held:
            signum, frame = held[0]
            previous[signum](signum, frame)
