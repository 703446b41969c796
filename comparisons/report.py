"""The comparison's report in markdown: every number and threshold in its text comes from the
constants the measures use (``compare.TOL``, ``measures.SLIPPED_REL``, ...)."""
from __future__ import annotations

from . import measures as M
from .compare import TOL, _fmt, rows_to_markdown


def three_way(results) -> str:
    """One row per measure, one column per pair: the difference and pass/fail."""
    names = [f"{a.name} vs {b.name}" for a, b, _, _ in results]
    order, cells, tols = [], {}, {}
    for k, (_, _, rows, _) in enumerate(results):
        for r in rows:
            if r.measure not in cells:
                order.append(r.measure)
                cells[r.measure] = [""] * len(results)
                tols[r.measure] = r.tolerance
            res = "" if r.ok is None else (" pass" if r.ok else " **FAIL**") + (" (ensemble)" if r.widened else "")
            val = _fmt(r.diff) if r.diff is not None else f"{_fmt(r.a)} / {_fmt(r.b)}"
            cells[r.measure][k] = val + res
    out = ["| measure | tolerance | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for m in order:
        out.append(f"| {m} | {tols[m]} | " + " | ".join(cells[m]) + " |")
    return "\n".join(out)


def _rates(protocols, dem) -> str:
    parts = []
    for s in dem:
        p = protocols[s.info["engine"]]
        txt = f"{s.name}: {p.rate:.3g} rad per time unit where contacts slide"
        if p.rate_elastic:
            txt += f", {p.rate_elastic:.3g} while every contact is below {p.elastic_ratio:g} of its Coulomb limit"
        parts.append(txt)
    return "; ".join(parts)


def what_was_compared(scene, protocols, dtheta, summary, dem) -> list:
    kw = next(iter(protocols.values())).kw_for(scene)
    return [
        "## What was compared",
        "",
        f"Scene: L = {scene.L} ({scene.n_sites} disks), mu = {scene.mu:g}, k_t = {scene.kt:g} k_n, "
        f"alpha0 = {scene.alpha0:g} deg, phi_g = {scene.phig:g} deg, walls {scene.walls}, "
        f"{scene.rotating}-wall rotating, theta 0 to {summary['theta_end']:g}.",
        "",
        f"- Model (`linmodel`, paper loop, dtheta = {dtheta:g}) with the paper's **rigid walls**, and with "
        f"**elastic walls** of the DEM's stiffness (k_w = {kw:g} k_n), so each DEM run is "
        "compared with the paper's model and with the model of the same walls.",
        "- DEM: " + "; ".join(f"{s.name} ({s.info.get('version')}), walls {s.walls}" for s in dem) + ". "
        f"Settled frictionless under gravity, friction switched on with every shear force zero, the "
        f"{scene.rotating}-wall turned about the model's pivot. Wall rates: {_rates(protocols, dem)}.",
        "- Mapping: N = -F_n / (m g); T = F_t / (k_t m g) along xi_perp / eta_perp; U, V, Phi from the body "
        "displacements and rotations since the settled state; Psi - Psi0 = sgn (T - B_T dq) (eqs. 6-7).",
        f"- Slipped set: abs(Psi - Psi0) > {M.SLIPPED_REL:.0%} of mu g_eta / k_t (the slip at the Coulomb limit "
        "of the least loaded eta contact), the same rule on both sides. Zone orientation: slip increments over "
        f"(theta - {TOL['orient_window']:g}, theta], eta contacts with at least {M.ZONE_REL:g} of the window's "
        f"largest increment, 8-neighbour clusters of at least {M.ZONE_MIN_SIZE}, increment-weighted principal "
        "axis of the contact midpoints in the real geometry.",
        "",
    ]


def verdict_section(summary) -> list:
    lines = ["## Verdict", ""]
    for c in summary["comparisons"]:
        lines.append(f"- **{c['a']}** ({c['walls_a']}) against **{c['b']}** ({c['walls_b']}): "
                     f"{c['passed']} of {c['asserted']} asserted measures pass.")
    model_pairs = [c for c in summary["comparisons"] if c["a"].startswith("model")]
    ok = all(c["passed"] == c["asserted"] for c in model_pairs)
    lines += ["", ("The paper's claim that the linearized model is consistent with DEM holds on this scene: "
                   "every asserted measure is within its tolerance." if ok else
                   "The paper's claim of consistency is **not** fully confirmed on this scene: the failing rows "
                   "below say where model and DEM part."), ""]
    return lines


def ensemble_section(summary) -> list:
    """What the model's round-off ensemble was and which tolerances it widened."""
    from .ensemble import ENSEMBLE_SIGMAS

    e = summary.get("ensemble")
    if not e:
        return []
    widened = {}
    for c in summary["comparisons"]:
        for r in c["rows"]:
            if r.get("widened"):
                widened.setdefault(r["measure"], []).append(f"{c['a']} vs {c['b']}: {r['tolerance']}")
    slip = e["total_slip"]
    late = ", ".join(f"theta = {k}: {v:.2%}" for k, v in slip.items() if float(k) in (4, 8, 12, 16, 20))
    lines = ["## The model's own spread (round-off ensemble)", "",
             f"The rigid-wall model was run {e['members'] - 1} more times with Psi^0 x (1 + {e['perturbation']:g} xi) "
             f"(seeds 1 to {e['members'] - 1}; {e['seconds']:.0f} s). Standard deviation over the {e['members']} runs, "
             f"relative to their mean: total slip {late}; wall torque up to {e['torque_max']:.2%} "
             f"({', '.join(f'theta = {k}: {v:.2%}' for k, v in e['torque_at'].items())}); mean zone angle "
             + (f"{e['zone_angle_mean']:.2f} deg." if e["zone_angle_mean"] is not None else "-."),
             "",
             f"Total slip, wall torque and the mean zone angle are asserted against max(tolerance, "
             f"{ENSEMBLE_SIGMAS:g} ensemble std) in every pair; every other row keeps its tolerance. Rows where the "
             "spread is the larger are marked '(ensemble)':", ""]
    lines += [f"- {m}: " + "; ".join(v) for m, v in widened.items()] or ["- none: the spread stays below every tolerance."]
    return lines + [""]


def pair_section(a, b, rows, det) -> list:
    lines = [f"## {a.name} against {b.name}", "", f"Walls: {a.name}: {a.walls}; {b.name}: {b.walls}.", "",
             rows_to_markdown(rows, a.name, b.name), ""]
    ex = {t: e for t, e in det["exceptions"].items() if e and t <= TOL["jaccard_mid_until"]}
    if ex:
        lines += ["Contacts in only one slipped set (i, j, dir, side a or b):", ""]
        for t, e in ex.items():
            shown = ", ".join(f"({i},{j},{d},{s})" for i, j, d, s in e[:12])
            lines.append(f"- theta = {t:g}: {len(e)}: {shown}{' ...' if len(e) > 12 else ''}")
        lines.append("")
    return lines


def closing_sections(summary, figs, scene) -> list:
    waited = summary.get("dem_waited_seconds", {})
    lines = ["## Run times", "", "| run | seconds (when it ran) | this request waited |", "|---|---|---|"]
    for k, v in summary["run_seconds"].items():
        w = waited.get(k)
        lines.append(f"| {k} | {v:.1f} | {'-' if w is None else f'{w:.1f}'} |")
    side = ("the engines ran side by side, one process each" if summary.get("engines_side_by_side")
            else "one engine" if len(waited) <= 1 else "the engines ran one after another")
    lines += ["", f"Whole comparison: {summary['total_seconds']:.1f} s of wall time ({side}; the model runs "
              "while the engines do). DEM runs are cached by a key of the scene, protocol, options and input "
              "files; a cached run shows the time it took when it ran, and this request's wait is then a few "
              "seconds.", "", "## Engine versions", ""]
    lines += [f"- {k}: {v}" for k, v in summary["engines"].items()]
    lines += ["", "## Figures", ""] + [f"- {k}: ![{k}]({v})" for k, v in figs.items()]
    lines += ["", "## How to read this", "",
              "Each table compares a reference (left column) with another run. 'pass'/'FAIL' rows are asserted "
              "with the tolerance shown; '-' rows are reported only. Fields are compared contact by contact "
              f"while the model is deterministic (slipped sets to theta = {TOL['jaccard_early_until']:g} at "
              f"Jaccard >= {TOL['jaccard_early']}, to {TOL['jaccard_mid_until']:g} at >= {TOL['jaccard_mid']}); "
              "later, when the shear zones compete, round-off alone moves individual fingers, so the late "
              "comparison uses robust measures (total slip, eta share, torque, orientation). Past the first "
              "tension/opened contact the linear model has left its validity (the DEM contact opens, the model "
              "keeps it).", ""]
    return lines


def report_text(scene, protocols, dtheta, models, dem, results, figs, summary) -> str:
    lines = ["# Model against DEM: " + ", ".join(s.name for s in dem), ""]
    lines += what_was_compared(scene, protocols, dtheta, summary, dem)
    lines += verdict_section(summary)
    lines += ensemble_section(summary)
    if len(results) > 2:
        lines += ["## All comparisons side by side", "", three_way(results), ""]
    for a, b, rows, det in results:
        lines += pair_section(a, b, rows, det)
    lines += closing_sections(summary, figs, scene)
    return "\n".join(lines)
