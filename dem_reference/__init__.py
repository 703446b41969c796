"""dem_reference: YADE scenes of the V-container, run headless, read back as lattice tables.

One module per job: ``units`` (physical units of the DEM and the model's rescaled ones),
``protocol`` (how a scene is driven), ``yade_script`` (the standalone YADE script),
``runner`` (runs it with no network port, caches results), ``reader`` (snapshots as
pandas tables in the model's vocabulary).
"""
from .protocol import Protocol, default_protocol
from .runner import DEMError, run, run_stock_yade, yade_available
from .reader import DemRun, load
from .units import Units, DEFAULT_UNITS
from .yade_script import write_script, script_text

__all__ = [
    "Protocol", "default_protocol", "DEMError", "run", "run_stock_yade", "yade_available",
    "DemRun", "load", "Units", "DEFAULT_UNITS", "write_script", "script_text",
]
