"""LIGGGHTS checkpoints and resumes, around the deck's own hooks (``dem_reference.liggghts.deck``).

A checkpoint is asked for by writing ``checkpoint/request.in``, which the deck includes after
every chunk of the turning loop: ``write_restart`` at that step, then ``checkpoint/position.txt``
(the step, the chunks done, theta and the settling step; renamed into place last, so it commits
the checkpoint). A resume runs the same deck with ``-var resume_step, resume_k, settle_step``.

What LIGGGHTS 3.8's restart file keeps: the atoms (positions, velocities, spins, to the bit),
the contact (shear) histories of the disk pairs, the wall meshes' moved nodes and the wall
motion's elapsed time. What it loses, and how it is rebuilt:

* the values of ``fix store/state`` (the rotation and displacement accumulators): the file has
  them, but LIGGGHTS drops restart data at the first run and crashes creating store/state
  before one; they are taken from the atom dump of the checkpoint's step (17 digits: exact),
  written here as atomfiles the deck reads;
* the random stream of ``normal()``, one per process and seeded once: the dither is a hash of
  the atom and the step instead, with no state to lose;
* the meshes' velocities: every setup (each ``run``) zeroes them before the wall forces, since
  the wall's motion is defined before the wall contacts, so a resumed run's first setup is like
  any other;
* a setup at the checkpoint's step rewrites that step's dumps with forces of the setup (a dump
  during the run has those of the step): the checkpoint's own dump files are kept aside and put
  back.
"""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from linmodel import infra

from .deck import CHECKPOINT_DIR, DUMP_DIR, REQUEST

POSITION = f"{CHECKPOINT_DIR}/position.txt"
NOOP = f"{CHECKPOINT_DIR}/noop.in"
KEPT = f"{CHECKPOINT_DIR}/kept"
# the accumulators in the atom dump's columns (id type x y vx vy omegaz fx fy f_rot f_acc[1] f_acc[2])
ACCUMULATORS = {"rot": 9, "accx": 10, "accy": 11}
STEP_FILE = re.compile(r"^[A-Za-z]+[._](\d+)\.(txt|vtk)$")


def request(work: Path, stop: bool = False):
    """Ask the running deck for a checkpoint after its current chunk (then to stop, if ``stop``)."""
    work = Path(work)
    ck = latest(work)
    if ck is not None:  # superseded restart files (a later one may be being written: not those)
        for p in (work / CHECKPOINT_DIR).glob("restart.*"):
            if p.suffix[1:].isdigit() and int(p.suffix[1:]) < ck["step"]:
                p.unlink(missing_ok=True)
    infra.write_text(work / NOOP, "# no checkpoint requested\n")
    lines = ["# a checkpoint asked for by dem_reference; the deck puts the no-op back when it ran",
             f"write_restart   {CHECKPOINT_DIR}/restart.*",
             'print           "DEM_CHECKPOINT step=$(step) k=${k} theta=${theta} settle_step=${settle_step}" '
             f"file {POSITION}.part",
             f"shell           mv {POSITION}.part {POSITION}",
             f"shell           mv {NOOP} {REQUEST}"]
    if stop:
        lines += ['print           "DEM_STOPPED theta=${theta} (resumable from here)"', "quit"]
    infra.write_text(work / REQUEST, "\n".join(lines) + "\n")


def _step_files(work: Path, step=None) -> list:
    """The dump files of ``work`` (one step's, if ``step``), as (path, step)."""
    out = []
    for d in (work / DUMP_DIR, work / DUMP_DIR / "vtk"):
        if d.is_dir():
            for p in d.iterdir():
                m = STEP_FILE.match(p.name)
                if m and (step is None or int(m.group(1)) == step):
                    out.append((p, int(m.group(1))))
    return out


def latest(work: Path) -> dict | None:
    """The committed checkpoint in ``work`` if its restart file and its step's atom dump are there."""
    work = Path(work)
    try:
        f = dict(re.findall(r"(\w+)=(\S+)", (work / POSITION).read_text()))
        ck = dict(theta=float(f["theta"]), step=int(f["step"]), k=int(f["k"]), settle_step=int(f["settle_step"]))
    except (OSError, KeyError, ValueError):
        return None
    restart = work / CHECKPOINT_DIR / f"restart.{ck['step']}"
    atoms = f"atoms.{ck['step']}.txt"
    if not (restart.is_file() and restart.stat().st_size > 0):
        return None
    if not ((work / DUMP_DIR / atoms).is_file() or (work / KEPT / DUMP_DIR / atoms).is_file()):
        return None
    return ck


def restore_kept(work: Path):
    """Put the dumps of a resume's own step back (a setup rewrote them)."""
    kept = Path(work) / KEPT
    if kept.is_dir():
        for p in sorted(kept.rglob("*")):
            if p.is_file():
                dest = Path(work) / p.relative_to(kept)
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(p, dest)
        shutil.rmtree(kept)


def prepare(work: Path, ck: dict):
    """``work`` as the checkpoint ``ck`` left it, and the atomfiles of its accumulators."""
    work = Path(work)
    restore_kept(work)
    step = ck["step"]
    for p, s in _step_files(work):
        if s > step:
            p.unlink()  # written after the checkpoint: the resume writes it again
    for p, _ in _step_files(work, step):
        dest = work / KEPT / p.relative_to(work)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(p, dest)
    rows = [ln.split() for ln in (work / DUMP_DIR / f"atoms.{step}.txt").read_text().splitlines()[9:] if ln.strip()]
    for name, col in ACCUMULATORS.items():  # the dump's text itself: no rounding on the way
        infra.write_text(work / CHECKPOINT_DIR / f"{name}.txt",
                         f"{len(rows)}\n" + "".join(f"{r[0]} {r[col]}\n" for r in rows))
    for p in (work / CHECKPOINT_DIR).iterdir():
        if p.name.startswith("restart.") and p.name != f"restart.{step}" or p.name.endswith((".in", ".part")):
            p.unlink()


def command_vars(ck: dict) -> list:
    return ["-var", "resume_step", str(ck["step"]), "-var", "resume_k", str(ck["k"]),
            "-var", "settle_step", str(ck["settle_step"])]
