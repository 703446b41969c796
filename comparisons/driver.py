"""``make compare``: the model and DEM engine(s) on the same scene, every measure, a report.

Rows of the report: the paper's rigid-wall model against each engine (stiff DEM walls: the
cross-check of the paper's claim), the elastic-wall model with the DEM's own wall stiffness
against each engine (like with like), and engine against engine when there are two.
"""
from __future__ import annotations

import dataclasses
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

import linmodel
from linmodel import io

from . import figures as F
from .compare import TOL, compare_sides, rows_to_markdown, verdict
from .sides import dem_side, model_side

ENGINES = ("yade", "liggghts")
SLIDING_RATE_FACTOR = 0.25  # YADE, of dem_reference's default rate; see run_compare
# LIGGGHTS turns at its default rate: slowing it *adds* error. Its kinematic slip reconstruction
# before the onset (max |dPsi| at theta = 2, L = 10) is 5e-4 at the default rate and 0.038 at a
# quarter of it (position increments per step shrink towards the round-off of the coordinates),
# and at L = 30 the default rate passes 58/58 measures, half of it 57/58, a quarter 41/58.
LIGGGHTS_RATE_FACTOR = 1.0


def engine_version(engine: str) -> str:
    pkg = {"yade": "yade", "liggghts": "liggghts"}[engine]
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", pkg], capture_output=True, text=True, timeout=20)
        return f"{pkg} {out.stdout.strip()}" if out.returncode == 0 else f"{pkg} (version unknown)"
    except Exception:
        return f"{pkg} (version unknown)"


def snapshot_thetas(theta_end: float):
    return [float(t) for t in range(1, int(np.floor(theta_end)) + 1)]


def run_engine(engine, scene, protocol, cache, progress, np=1, liggghts_rate=None):
    """Run (or reuse from the cache) one engine on the scene; the loaded run."""
    import dem_reference

    if engine == "yade":
        return dem_reference.load(dem_reference.run(scene, protocol, cache_dir=cache, progress=progress))
    from dem_reference import liggghts_runner

    # one rate throughout: LIGGGHTS has no Coulomb ratio inside the engine to switch on
    p = protocol.replace(rate_elastic=None, rate=liggghts_rate or protocol.rate)
    return dem_reference.load(liggghts_runner.run(scene, p, cache_dir=cache, np=np, progress=progress))


def run_compare(scene, engines=("yade",), theta_end=20.0, dtheta=1e-4, out="reports/compare",
                cache=".cache/dem", progress=True, protocol=None, np=1, rate_factor=SLIDING_RATE_FACTOR):
    """Run everything, write ``out/report.md``, ``out/summary.json`` and the PNG figures."""
    import dem_reference

    out = Path(out)
    cache = Path(cache)
    t0 = time.perf_counter()
    snaps = snapshot_thetas(theta_end)
    if protocol is None:
        base = dem_reference.default_protocol(scene)
        # Where contacts slide the DEM must turn slower than the engine's default to follow the
        # model's fingers: at L = 30 the slipped-set Jaccard at theta = 14 went 0.896 -> 0.939 ->
        # 0.982 for the default rate, a half and a quarter of it (torque 0.38% -> 0.17% -> 0.11%).
        # Until the first contact nears its limit the state is elastic and a faster rate is free.
        protocol = base.replace(theta_end=theta_end, snapshots=tuple(snaps), rate=rate_factor * base.rate,
                                rate_elastic=base.rate)
        liggghts_rate = LIGGGHTS_RATE_FACTOR * base.rate
    else:
        liggghts_rate = None
    kw = protocol.kw_for(scene)
    rigid = dataclasses.replace(scene, kw=None)
    elastic = dataclasses.replace(scene, kw=kw)
    model_runs = {}
    for label, sc in (("model, rigid walls", rigid), (f"model, k_w = {kw:g}", elastic)):
        if progress:
            print(f"[compare] {label}: L = {sc.L}, theta 0..{theta_end}, dtheta = {dtheta}", flush=True)
        model_runs[label] = linmodel.simulate(sc, theta_end=theta_end, dtheta=dtheta, snapshots=[0.0] + snaps,
                                              progress=progress)
    sides = {label: model_side(r, label) for label, r in model_runs.items()}
    ops = next(iter(model_runs.values())).ops
    dem = {}
    for eng in engines:
        if progress:
            print(f"[compare] {eng}: L = {scene.L}, walls k_w = {kw:g} k_n", flush=True)
        run = run_engine(eng, scene, protocol, cache, progress, np=np, liggghts_rate=liggghts_rate)
        dem[eng] = dem_side(run, ops, eng.upper() if eng == "yade" else "LIGGGHTS", eng)
        dem[eng].info["version"] = engine_version(eng)
        dem[eng].info["rate"] = protocol.rate if eng == "yade" else (liggghts_rate or protocol.rate)
    # pairs: (reference, other)
    m_rigid, m_el = sides["model, rigid walls"], sides[f"model, k_w = {kw:g}"]
    pairs = []
    for eng, d in dem.items():
        pairs.append((m_rigid, d))
        pairs.append((m_el, d))
    if len(dem) == 2:
        a, b = dem.values()
        pairs.append((a, b))
    results = []
    for a, b in pairs:
        rows, details = compare_sides(a, b)
        results.append((a, b, rows, details))
    out.mkdir(parents=True, exist_ok=True)
    figs = _figures(out, [m_rigid] + list(dem.values()), results, snaps)
    summary = _summary(scene, protocol, dtheta, theta_end, sides, dem, results, figs, time.perf_counter() - t0)
    io.write_json(out / "summary.json", summary)
    (out / "report.md").write_text(_report(scene, protocol, dtheta, sides, dem, results, figs, summary))
    return summary


def _figures(out, sides, results, snaps):
    figs = {}
    sel = [t for t in (2, 4, 8, 12, 16, 20) if t in snaps] or snaps[-3:]
    p = out / "slip_maps.png"
    F.slip_maps(sides, sel, p)
    figs["slip maps"] = p.name
    p = out / "N_maps.png"
    F.n_maps(sides, [0.0, snaps[-1]], p)
    figs["N maps"] = p.name
    p = out / "histories.png"
    F.histories(sides, p)
    figs["histories"] = p.name
    a, b, rows, det = results[0]
    p = out / "orientation.png"
    F.orientation([det["orientation"]["a"], det["orientation"]["b"]], p, [a.name, b.name])
    figs["orientation"] = p.name
    return figs


def _summary(scene, protocol, dtheta, theta_end, sides, dem, results, figs, seconds):
    comps = []
    for a, b, rows, det in results:
        npass, n = verdict(rows)
        comps.append(dict(a=a.name, b=b.name, walls_a=a.walls, walls_b=b.walls, passed=npass, asserted=n,
                          rows=[r.as_dict() for r in rows]))
    return dict(
        scene=scene.to_dict(), protocol=protocol.to_dict(), model_dtheta=dtheta, theta_end=theta_end,
        run_seconds={**{k: s.seconds for k, s in sides.items()}, **{k: s.seconds for k, s in dem.items()}},
        engines={k: s.info.get("version") for k, s in dem.items()},
        dem_rates={k: s.info.get("rate") for k, s in dem.items()},
        onset={**{k: s.onset for k, s in sides.items()}, **{k: s.onset for k, s in dem.items()}},
        comparisons=comps, figures=figs, total_seconds=seconds,
        machine=dict(python=platform.python_version(), node=platform.node(), cpu=platform.processor()),
    )


def three_way(results) -> str:
    """One row per measure, one column per pair: the difference and pass/fail."""
    from .compare import _fmt

    names = [f"{a.name} vs {b.name}" for a, b, _, _ in results]
    order, cells, tols = [], {}, {}
    for k, (_, _, rows, _) in enumerate(results):
        for r in rows:
            if r.measure not in cells:
                order.append(r.measure)
                cells[r.measure] = [""] * len(results)
                tols[r.measure] = r.tolerance
            res = "" if r.ok is None else (" pass" if r.ok else " **FAIL**")
            val = _fmt(r.diff) if r.diff is not None else f"{_fmt(r.a)} / {_fmt(r.b)}"
            cells[r.measure][k] = val + res
    out = ["| measure | tolerance | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for m in order:
        out.append(f"| {m} | {tols[m]} | " + " | ".join(cells[m]) + " |")
    return "\n".join(out)


def _report(scene, protocol, dtheta, sides, dem, results, figs, summary):
    lines = ["# Model against DEM: " + ", ".join(s.name for s in dem.values()), ""]
    lines += [
        "## What was compared",
        "",
        f"Scene: L = {scene.L} ({scene.n_sites} disks), mu = {scene.mu:g}, k_t = {scene.kt:g} k_n, "
        f"alpha0 = {scene.alpha0:g} deg, phi_g = {scene.phig:g} deg, walls {scene.walls}, "
        f"{scene.rotating}-wall rotating, theta 0 to {summary['theta_end']:g}.",
        "",
        f"- Model (`linmodel`, paper loop, dtheta = {dtheta:g}) with the paper's **rigid walls**, and with "
        f"**elastic walls** of the DEM's stiffness (k_w = {protocol.kw_for(scene):g} k_n), so each DEM run is "
        "compared with the paper's model and with the model of the same walls.",
        "- DEM: " + "; ".join(f"{s.name} ({s.info.get('version')}), walls {s.walls}" for s in dem.values()) + ". "
        f"Settled frictionless under gravity, friction switched on with every shear force zero, the "
        f"{scene.rotating}-wall turned about the model's pivot. Wall rate {protocol.rate:.3g} rad per time unit"
        + (f" ({protocol.rate_elastic:.3g} while every contact is below {protocol.elastic_ratio:g} of its limit)"
           if protocol.rate_elastic else "") + f", local damping {protocol.damping:g} (YADE)"
        + ("".join(f"; {k}: {v:.3g} rad per time unit throughout" for k, v in summary["dem_rates"].items()
                   if k != "yade")) + ".",
        "- Mapping: N = -F_n / (m g); T = F_t / (k_t m g) along xi_perp / eta_perp; U, V, Phi from the body "
        "displacements and rotations since the settled state; Psi - Psi0 = sgn (T - B_T dq) (eqs. 6-7).",
        "- Slipped set: |Psi - Psi0| > 1% of mu g_eta / k_t (the slip at the Coulomb limit of the least "
        "loaded eta contact), the same rule on both sides. Zone orientation: slip increments over "
        "(theta - 2, theta], eta contacts with at least 0.2 of the window's largest increment, 8-neighbour "
        "clusters of >= 4, increment-weighted principal axis of the contact midpoints in the real geometry.",
        "",
        "## Verdict",
        "",
    ]
    for c in summary["comparisons"]:
        lines.append(f"- **{c['a']}** ({c['walls_a']}) against **{c['b']}** ({c['walls_b']}): "
                     f"{c['passed']} of {c['asserted']} asserted measures pass.")
    first = summary["comparisons"][0]
    ok = first["passed"] == first["asserted"]
    lines += ["", ("The paper's claim that the linearized model is consistent with DEM holds on this scene: "
                   "every asserted measure is within its tolerance." if ok else
                   "The paper's claim of consistency is **not** fully confirmed on this scene: the failing rows "
                   "below say where model and DEM part; see the notes after each table."), ""]
    if len(results) > 2:
        lines += ["## All comparisons side by side", "", three_way(results), ""]
    for a, b, rows, det in results:
        lines += [f"## {a.name} against {b.name}", "", f"Walls: {a.name}: {a.walls}; {b.name}: {b.walls}.", "",
                  rows_to_markdown(rows, a.name, b.name), ""]
        ex = {t: e for t, e in det["exceptions"].items() if e and t <= TOL["jaccard_mid_until"]}
        if ex:
            lines.append("Contacts in only one slipped set (i, j, dir, side):")
            lines.append("")
            for t, e in ex.items():
                shown = ", ".join(f"({i},{j},{d},{'a' if s == 'a' else 'b'})" for i, j, d, s in e[:12])
                lines.append(f"- theta = {t:g}: {len(e)}: {shown}{' ...' if len(e) > 12 else ''}")
            lines.append("")
    lines += ["## Run times", "", "| run | seconds |", "|---|---|"]
    for k, v in summary["run_seconds"].items():
        lines.append(f"| {k} | {v:.1f} |")
    lines += ["", "DEM runs are cached under `.cache/dem` by a key of the scene, protocol and script; a cached "
              "run shows the time it took when it ran.", "", "## Engine versions", ""]
    for k, v in summary["engines"].items():
        lines.append(f"- {k}: {v}")
    lines += ["", "## Figures", ""]
    for k, v in figs.items():
        lines.append(f"- {k}: ![{k}]({v})")
    lines += ["", "## How to read this", "",
              "Each table compares a reference (left column) with another run. 'pass'/'FAIL' rows are asserted "
              "with the tolerance shown; '-' rows are reported only. Fields are compared contact by contact "
              "while the model is deterministic (theta <= 8 at L = 30); later, when the shear zones compete, "
              "round-off alone moves individual fingers, so the late comparison uses robust measures (total "
              "slip, eta share, torque, orientation). Past the first tension/opened contact the linear model "
              "has left its validity (the DEM contact opens, the model keeps it).", ""]
    return "\n".join(lines)
