"""linmodel: Kitsunezaki's linearized lattice model of a granular packing in a V-container."""
from .scene import Scene, SceneError, paper_scene
from .simulate import Result, load_run, simulate

__all__ = ["Scene", "SceneError", "paper_scene", "simulate", "load_run", "Result"]
