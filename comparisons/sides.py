"""One uniform view of a run, model or DEM, so every measure is applied to both unchanged."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from .mapping import dem_fields, model_fields


@dataclass
class Side:
    name: str  # column title in the report
    walls: str  # which walls this side used
    scene: object
    ops: object
    thetas: list  # snapshot thetas
    fields: Callable  # theta -> dict(N, T, dPsi, present, q)
    history: pd.DataFrame  # theta, max_ratio, wall_torque
    onset: float | None
    seconds: float
    info: dict = field(default_factory=dict)
    robust_onset: float | None = None  # when a tenth of the first slip's row has slipped
    variants: list = field(default_factory=list)  # equivalent runs of this side: its uncertainty
    _cache: dict = field(default_factory=dict)

    def at(self, theta: float) -> dict:
        key = round(float(theta), 9)
        if key not in self._cache:
            self._cache[key] = self.fields(theta)
        return self._cache[key]


def model_side(res, name: str) -> Side:
    sc = res.scene
    if sc.kw is not None:
        walls = f"elastic, k_w = {sc.kw:g} k_n"
    else:
        walls = "fixed (the paper's alternative)" if sc.walls == "fixed" else "rigid (paper)"
    h = res.history[["theta", "max_ratio", "wall_torque", "n_tension"]].copy()
    return Side(name=name, walls=walls, scene=sc, ops=res.ops, thetas=sorted(res.snapshots),
                fields=lambda th: model_fields(res, th), history=h,
                onset=res.onset_theta_exact, seconds=res.summary["wall_seconds"],
                robust_onset=res.summary.get("onset_theta_robust"),
                info=dict(onset_stepped=res.onset_theta, dtheta=res.summary["dtheta"],
                          method=res.summary["method"]))


def dem_side(run, ops, name: str, engine: str) -> Side:
    b0 = run.bodies(0.0)
    h = run.history()
    hist = pd.DataFrame({"theta": h["theta"], "max_ratio": h["max_ratio"], "wall_torque": h["torque_row"]})
    walls = ("fixed (wall particles moved with their wall point)" if run.scene.walls == "fixed"
             else f"elastic, k_w = {run.kw:g} k_n (DEM)")
    return Side(name=name, walls=walls, scene=run.scene, ops=ops,
                thetas=[t for t in run.thetas], fields=lambda th: dem_fields(run, th, ops, bodies0=b0),
                history=hist, onset=run.onset(), seconds=float(run.meta.get("wall_seconds") or np.nan),
                robust_onset=run.robust_onset(),
                info=dict(engine=engine, path=str(run.path), version=run.meta.get("engine_version", ""),
                          segments=1 + len(run.meta.get("resumed_from_theta") or []),
                          untimed_segments=int(run.meta.get("wall_seconds_untimed_segments", 0)),
                          settled_from=run.meta.get("settled_from"), settle_seconds=run.meta.get("settle_seconds")))
