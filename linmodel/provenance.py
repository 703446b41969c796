"""What a result was made with: the Python, the platform and the versions of the packages that
can change its numbers, recorded in every ``summary.json`` (model, DEM and comparison) and shown
in the report, so that a rerun next month can say whether it ran in the same environment."""
from __future__ import annotations

import functools
import platform
from importlib import metadata

# the packages whose versions reach the numbers (numerics, tables, the kernel, the sweeps)
PACKAGES = ("numpy", "scipy", "pandas", "numba", "llvmlite", "matplotlib", "dask", "distributed", "meshio")


@functools.lru_cache(maxsize=1)
def environment() -> dict:
    """``{"python", "platform", "packages": {name: version or None}}`` of this process."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return dict(python=platform.python_version(), platform=f"{platform.system()} {platform.machine()}",
                packages=versions)


def describe(env: dict | None) -> str:
    """One line for a report: ``Python 3.11.7, numpy 2.4.6, scipy 1.17.1, ...``."""
    if not env:
        return "not recorded"
    pk = ", ".join(f"{k} {v}" for k, v in env.get("packages", {}).items() if v)
    return f"Python {env.get('python')} on {env.get('platform')}; {pk}"
