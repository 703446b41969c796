"""linmodel: Kitsunezaki's linearized lattice model of a granular packing in a V-container."""
from .scene import Scene, SceneError, paper_scene

__all__ = ["Scene", "SceneError", "paper_scene"]
