"""The runs that measure each side's uncertainty: physically equivalent runs of the same scene.

The model: the paper's rigid walls and walls as stiff as the DEM's (both are compared with the
engines), walls ten times stiffer still, half the step, and every contact's line of centres
turned at random by ``DIRECTION_PERTURBATION`` radians (seeds 1, 2, ...), as disks placed off
their sites would have them. Round-off (a ``1e-12`` change of ``Psi^0``) does not reach the
competition of the zones, and a change of the radii alone does not enter the linear model at
all; the turned contacts do (measured: ``benchmarks/results/model_variants_L30_mu*.csv``, by
``benchmarks/bench_model_variants.py``). Each engine declares its own variants
(``Engine.uncertainty_variants``: half the rate, the disks started off their sites by a
thousandth of ``m g / k_n``, which sets the late chaos on another path as the turned contacts do
the model's, and YADE's other damping).

A model run is a cache entry (``linmodel.cache``) keyed by everything that determines it, the
model's code included, so a rerun of a comparison reuses it; the runs are independent tasks,
serial or on a Dask cluster.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import dem_reference
import linmodel
from linmodel import cache as cache_mod

from .sides import dem_side, model_side

DIRECTION_PERTURBATION = 1e-6
STIFFER_WALLS = 10.0  # the variant's walls, in units of the DEM's wall stiffness


@dataclasses.dataclass(frozen=True)
class ModelRun:
    """One run of the model: the scene, the step and the disks' radius perturbation."""

    label: str
    scene: object
    dtheta: float
    direction_perturbation: float = 0.0
    seed: int = 0
    compared: bool = False  # a side of the comparison (else a variant only)
    method: str = "fast"


def model_runs(scene, kw, dtheta, perturbed: int = 2, variants: bool = True) -> list:
    """The compared model sides (rigid walls; the DEM's walls for sliding scenes) and, with
    ``variants``, the runs that measure their uncertainty."""
    runs = [ModelRun("model, rigid walls", dataclasses.replace(scene, kw=None), dtheta, compared=True)]
    if scene.walls == "sliding":
        runs.append(ModelRun(f"model, k_w = {kw:g}", dataclasses.replace(scene, kw=kw), dtheta, compared=True))
    if not variants:
        return runs
    if scene.walls == "sliding":
        runs.append(ModelRun(f"model, k_w = {STIFFER_WALLS * kw:g}", dataclasses.replace(scene, kw=STIFFER_WALLS * kw),
                             dtheta))
    base = runs[0].scene
    runs.append(ModelRun("model, rigid walls, dtheta / 2", base, dtheta / 2))
    runs += [ModelRun(f"model, rigid walls, contacts turned by {DIRECTION_PERTURBATION:g} xi, seed {k}", base, dtheta,
                      DIRECTION_PERTURBATION, k) for k in range(1, perturbed + 1)]
    return runs


def _model_code() -> str:
    h = hashlib.sha256()
    for f in sorted(Path(linmodel.__file__).parent.glob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def model_entry(run: ModelRun, theta_end: float, snaps, cache_dir) -> Path:
    key = hashlib.sha256(json.dumps(dict(scene=run.scene.to_dict(), theta_end=theta_end, dtheta=run.dtheta,
                                         snaps=[float(t) for t in snaps], direction=run.direction_perturbation,
                                         seed=run.seed, method=run.method, code=_model_code()),
                                    sort_keys=True).encode()).hexdigest()
    return Path(cache_dir) / "model" / f"model-L{run.scene.L}-{key[:20]}"


def run_model(run: ModelRun, theta_end: float, snaps, cache_dir, progress: bool = False) -> str:
    """The run's cache entry (built if missing or damaged); its path (a task: plain arguments)."""
    def make(work):
        linmodel.simulate(run.scene, theta_end=theta_end, dtheta=run.dtheta, snapshots=[0.0] + list(snaps),
                          out=work, paraview=False, direction_perturbation=run.direction_perturbation, seed=run.seed,
                          method=run.method, progress=progress)
    path, _ = cache_mod.get(model_entry(run, theta_end, snaps, cache_dir), make, label="compare", quiet=not progress)
    return str(path)


def model_sides(runs, theta_end, snaps, cache_dir, progress=False, client=None) -> list:
    """Every run as a comparison side, in the order of ``runs``: serial, or as tasks on ``client``
    (a Dask client) when one is given."""
    if progress:
        for r in runs:
            print(f"[compare] {r.label}: L = {r.scene.L}, theta 0..{theta_end}, dtheta = {r.dtheta:g}", flush=True)
    if client is None:
        paths = [run_model(r, theta_end, snaps, cache_dir, progress) for r in runs]
    else:
        futures = [client.submit(run_model, r, theta_end, snaps, str(cache_dir), False, pure=False,
                                 key=f"model-{k}-{r.label}") for k, r in enumerate(runs)]
        paths = client.gather(futures)
    return [model_side(linmodel.load_run(p), r.label) for p, r in zip(paths, runs)]


def attach_variants(sides, others):
    """Each side's variants: every other side of its kind (the model's runs measure both compared
    model sides' uncertainty)."""
    for s in sides:
        s.variants = [o for o in sides + others if o is not s]
    return sides


def engine_runs(engine, protocol, options, variants: bool = True) -> list:
    """``[(label, protocol, options)]``: the engine's run and, with ``variants``, its own
    uncertainty variants."""
    runs = [(engine.title, protocol, options)]
    if variants:
        runs += [(f"{engine.title}, {label}", p, o) for label, p, o in engine.uncertainty_variants(protocol, options)]
    return runs


def dem_run_side(engine, label, path, ops, protocol, waited) -> object:
    side = dem_side(dem_reference.load(path), ops, label, engine.name)
    side.info.update(version=engine.version(), rate=protocol.rate, rate_elastic=protocol.rate_elastic,
                     waited_seconds=waited)
    return side
