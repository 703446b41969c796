"""What several engine tests need and the product does not: the LIGGGHTS input script alone,
and a YADE script run with the stock launcher (which opens network ports: for checking that the
script stands alone, never for production runs)."""
from __future__ import annotations

from pathlib import Path

from dem_reference.liggghts import ENGINE as LIGGGHTS
from dem_reference.liggghts.deck import DECK
from dem_reference.limits import RunLimits
from dem_reference.process import execute
from dem_reference.protocol import Protocol
from dem_reference.yade import STOCK_YADE


def deck_text(scene, protocol=None, options=None) -> str:
    """The LIGGGHTS input script of a request (its data file and meshes left out)."""
    return LIGGGHTS.inputs(scene, protocol or Protocol(), options or LIGGGHTS.Options())[DECK]


def run_stock_yade(script, out_dir, *, time_limit: float = 600.0, progress: bool = False) -> float:
    """Run a generated script with the stock launcher ``yade -n -x`` (it opens network ports:
    for checking that the script stands alone, not for production runs); its wall time."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = [STOCK_YADE, "-n", "-x", "-j1", str(Path(script).resolve()), f"out={out_dir.resolve()}"]
    return execute(cmd, out_dir, label="yade (stock)", limits=RunLimits(time_limit=time_limit),
                   progress=progress)["seconds"]


