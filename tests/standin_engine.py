"""A stand-in DEM engine for tests that need an engine process without a real engine: always
available, nothing to install; each test gives it its input files and its command."""
from dem_reference.engine import Engine


class StandInEngine(Engine):
    packages = ("none",)

    def available(self):
        return True

    def version(self):
        return "stand-in"
