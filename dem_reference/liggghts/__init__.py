"""LIGGGHTS 3.8 (Debian's ``liggghts``) behind the engine interface: a deck with its data file
and wall meshes, run serially (an isolated MPI singleton, no network port) or under
``mpirun -np N``, its dumps read back frame by frame."""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from ..engine import Engine
from ..geometry import Geometry
from ..protocol import liggghts_settle_tol
from . import checkpoint as ckpt
from . import collect as collect_module
from . import layout
from .deck import DATA, DECK, DUMP_DIR, check, input_texts
from .layout import DeckGeometry
from .options import DeckError, LiggghtsOptions

LIGGGHTS = os.environ.get("DEM_LIGGGHTS", "liggghts")
MPIRUN = os.environ.get("DEM_MPIRUN", "mpirun")
# The Debian binary is linked with Open MPI 4.1: even a serial run calls MPI_Init, which by
# default spawns an ``orted`` and listens on TCP on all interfaces (the tcp btl too). Serial
# runs are isolated singletons with shared-memory transports only: no listening socket.
SERIAL_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader"}
# With np > 1 the ranks talk through shared memory, but mpirun's own runtime (ORTE) keeps TCP
# listeners for its out-of-band messages, and Open MPI 4.1 binds them to INADDR_ANY and
# in6addr_any whatever the MCA parameters say (oob_tcp_if_include only chooses the addresses
# it advertises; "oob ^tcp" leaves no transport and mpirun refuses to start). Only its PMIx
# tool listener is on 127.0.0.1. So mpirun runs in a private network namespace holding
# nothing but the loopback interface: 0.0.0.0 there is 127.0.0.1, and nothing it opens is
# reachable from outside (tests/test_dem_liggghts.py reads the addresses in its namespace).
MPI_ARGS = ["--allow-run-as-root", "--mca", "btl", "self,vader", "--mca", "oob_tcp_if_include", "lo"]
UNSHARE = os.environ.get("DEM_UNSHARE", "unshare")
# LIGGGHTS writes to a pipe in blocks: line buffering lets its progress lines arrive as printed
# (what the stall limit watches)
LINE_BUFFERED = ["stdbuf", "-oL"] if shutil.which("stdbuf") else []
# ``ip`` (iproute2) brings the new namespace's loopback up; mpirun then replaces the shell
LOOPBACK_ONLY = [UNSHARE, "--net", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh"]


def private_network_available() -> str | None:
    """None if a private network namespace can be made here (root, or user namespaces), else why not."""

    if shutil.which(UNSHARE) is None or shutil.which("ip") is None:
        return "needs unshare (util-linux) and ip (iproute2)"
    try:
        r = subprocess.run([*LOOPBACK_ONLY, "true"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"unshare --net failed: {e}"
    return None if r.returncode == 0 else f"unshare --net failed: {r.stderr.strip() or r.returncode}"


def liggghts_available() -> bool:
    return shutil.which(LIGGGHTS) is not None


def mpirun_available() -> bool:
    return shutil.which(MPIRUN) is not None


class LiggghtsEngine(Engine):
    name = "liggghts"
    title = "LIGGGHTS"
    packages = ("liggghts", "openmpi-bin")
    driving = "turns at the set rate, its steps per history row rounded to whole steps"
    write_command = "write-deck"
    Options = LiggghtsOptions
    progress_prefixes = ("DEM_PROGRESS", "DEM_SETTLED", "DEM_CHECKPOINT", "DEM_STOPPED", "DEM_DONE", "DEM_ERROR",
                         "ERROR")
    error_prefixes = ("DEM_ERROR", "ERROR")
    markers = {"settled": "DEM_SETTLED", "version": "LIGGGHTS (Version", "stopped": "DEM_STOPPED"}

    def available(self) -> bool:
        return liggghts_available()

    def fully_installed(self) -> bool:
        return liggghts_available() and mpirun_available()

    def comparison_protocol(self, base, rate_factor, scene=None):
        # One rate throughout (the deck has no state-driven rate): the default one. With the
        # displacement accumulators and the dither, slower rates add no accuracy
        # (docs/dem_protocol.md). Settled tighter than YADE: liggghts_settle_tol.
        settle_tol = base.settle_tol if scene is None else liggghts_settle_tol(scene.L, base.settle_tol)
        return base.replace(rate_elastic=None, settle_tol=settle_tol)

    def check(self, scene, protocol, options):
        check(scene, protocol, options)
        if options.np > 1 and not mpirun_available():
            raise DeckError(f"np = {options.np} needs {MPIRUN}: apt-get install -y openmpi-bin")
        if options.np > 1 and (why := private_network_available()):
            raise DeckError(f"np = {options.np} runs mpirun in a private network namespace (its runtime "
                            f"listens on every interface otherwise), which this machine refuses: {why}")

    def inputs(self, scene, protocol, options):
        return input_texts(scene, protocol, options)

    def write_inputs(self, scene, protocol, options, directory):
        main = super().write_inputs(scene, protocol, options, directory)
        (Path(directory) / DUMP_DIR).mkdir(exist_ok=True)  # the deck writes its log and dumps there
        return main

    def command(self, work, options, resume=None):
        base = [*LINE_BUFFERED, LIGGGHTS, "-in", DECK, "-log", "none"] + (ckpt.command_vars(resume) if resume else [])
        if options.np <= 1:
            return base
        return [*LOOPBACK_ONLY, MPIRUN, *MPI_ARGS, "-np", str(int(options.np)), *base]

    def post_processing(self):
        return (collect_module, layout)

    def time_steps(self, scene, protocol, options):
        n_h, _, n_int, _ = DeckGeometry(Geometry(scene, protocol), options).turning_plan()
        return float(n_h) * n_int

    def checkpoint(self, work):
        return ckpt.latest(work)

    def request_checkpoint(self, work, stop=False):
        ckpt.request(work, stop)

    def prepare_resume(self, work, checkpoint):
        ckpt.prepare(work, checkpoint)

    def discard_raw(self, work):
        for f in (work / DUMP_DIR).glob("*.txt"):
            f.unlink()
        shutil.rmtree(work / ckpt.CHECKPOINT_DIR, ignore_errors=True)

    def env(self, options):
        return SERIAL_ENV if options.np <= 1 else {}

    def cache_tag(self, options) -> str:
        return f"np{int(options.np)}"

    def collect(self, work, scene, protocol, options, info):
        ckpt.restore_kept(work)
        return collect_module.collect(work, scene, protocol, options, info)


ENGINE = LiggghtsEngine()

__all__ = ["ENGINE", "LiggghtsEngine", "LiggghtsOptions", "DeckError", "liggghts_available", "mpirun_available",
           "DATA", "DECK", "private_network_available"]
