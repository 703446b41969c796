"""The comparison's report: the verdict and a dozen headline measures on top, the failing rows
with their reasons where known, what was compared, figures, times. Every row of every pair is
in ``rows.csv`` beside it. Every number and threshold in the text comes from the constants the
measures use (``compare.TOL``, ``measures.SLIPPED_REL``, ...); no cell holds a ``|``, so the
tables render in any CommonMark renderer with tables (GFM)."""
from __future__ import annotations

import csv
import io as _io
import json
import re
from pathlib import Path

from linmodel.provenance import describe

from . import measures as M
from .compare import ENSEMBLE_SIGMAS, TOL, _fmt

ROW_FIELDS = ["pair", "measure", "theta", "side_a", "side_b", "value_a", "value_b", "difference", "score",
              "tolerance", "pass"]

# Measured reasons for rows that fail, as data (explanations.json): which pairs, the scene (L, mu)
# they were measured on, a pattern of the measure's name, and the text citing the measurement
EXPLANATIONS = Path(__file__).with_name("explanations.json")
KNOWN_REASONS: list[tuple[str, int, float, str, str]] = [
    (pair, e["L"], e["mu"], e["measure"], e["text"])
    for e in json.loads(EXPLANATIONS.read_text())["explanations"] for pair in e["pairs"]]


def side_key(side) -> str:
    """A side's name in KNOWN_REASONS: its engine, or "model"."""
    return side.info.get("engine") or "model"


def reason_for(pair: str, L: int, mu: float, measure: str) -> str | None:
    for p, size, friction, pattern, why in KNOWN_REASONS:
        if p == pair and size == L and abs(friction - mu) < 1e-12 and re.search(pattern, measure):
            return why
    return None


def _cell(x) -> str:
    return _fmt(x).replace("|", "/")


def rows_csv(results) -> str:
    """Every row of every pair, one line each (the tidy table the report summarizes)."""
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=ROW_FIELDS)
    w.writeheader()
    for a, b, rows, _ in results:
        for r in rows:
            w.writerow(dict(pair=f"{a.name} vs {b.name}", measure=r.measure, theta=r.theta, side_a=a.name,
                            side_b=b.name, value_a=r.a, value_b=r.b, difference=r.diff, score=r.score,
                            tolerance=r.tolerance, **{"pass": "" if r.ok is None else r.ok}))
    return buf.getvalue()


def _headline_names(rows) -> list:
    """About a dozen rows that say the most: onset and where, the fields before it, the slipped
    sets at the end of each window, slip and torque at the last asserted theta, orientation."""
    names = [r.measure for r in rows]
    pick = ["onset theta", "depth of first slip (L-1-i-j)", "initial N (rel. L2)"]
    pick += [n for n in names if n.startswith("pre-onset T")]
    for until in (TOL["jaccard_early_until"], TOL["jaccard_mid_until"]):
        j = [r for r in rows if r.measure.startswith("slipped set Jaccard") and r.theta is not None and r.theta <= until]
        pick += [j[-1].measure] if j else []
    for prefix in ("total slip", "eta share of slip"):
        c = [r for r in rows if r.measure.startswith(prefix) and r.ok is not None]
        pick += [c[-1].measure] if c else []
    pick += [n for n in names if n.startswith("wall torque") or n.startswith("mean zone angle")
             or n.startswith("first theta with tension")]
    return list(dict.fromkeys(n for n in pick if n in names))


def headline_table(results) -> str:
    names = _headline_names(results[0][2])
    head = "| measure | tolerance | " + " | ".join(f"{a.name} vs {b.name}" for a, b, _, _ in results) + " |"
    out = [head, "|---|---|" + "---|" * len(results)]
    for n in names:
        cells, tol = [], ""
        for _, _, rows, _ in results:
            r = next((x for x in rows if x.measure == n), None)
            if r is None:
                cells.append("")
                continue
            tol = r.tolerance
            val = _cell(r.diff) if r.diff is not None else f"{_cell(r.a)} / {_cell(r.b)}"
            cells.append(val + ("" if r.ok is None else (" pass" if r.ok else " **FAIL**"))
                         + (" (ensemble)" if r.widened else ""))
        out.append(f"| {n} | {tol} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def verdict_section(summary) -> list:
    lines = ["## Verdict", ""]
    for c in summary["comparisons"]:
        lines.append(f"- **{c['a']}** against **{c['b']}**: {c['passed']} of {c['asserted']} asserted measures pass.")
    model_pairs = [c for c in summary["comparisons"] if c["a"].startswith("model")]
    ok = all(c["passed"] == c["asserted"] for c in model_pairs)
    lines += ["", ("The paper's claim that the linearized model is consistent with DEM holds on this scene: "
                   "every asserted measure of every model-DEM pair is within its tolerance." if ok else
                   "The paper's claim of consistency is **not** fully confirmed on this scene: the failing rows "
                   "are listed below, with the reason where it was measured."), ""]
    return lines


def ensemble_section(summary) -> list:
    """What the model's round-off ensemble was and which tolerances it widened."""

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


def failures_section(results) -> list:
    """The failing rows, each with its measured reason: a reason shared by several rows is
    written once below the table and referred to by its number."""
    bad = [(a, b, r) for a, b, rows, _ in results for r in rows if r.ok is False]
    if not bad:
        return []
    lines = ["## Failing rows", "", "| pair | measure | value | tolerance | reason |", "|---|---|---|---|---|"]
    reasons: list[str] = []
    for a, b, r in bad:
        why = reason_for(f"{side_key(a)} vs {side_key(b)}", b.scene.L, b.scene.mu, r.measure)
        if why is None:
            cell = "not established"
        else:
            if why not in reasons:
                reasons.append(why)
            cell = f"[{reasons.index(why) + 1}]"
        val = _cell(r.diff) if r.diff is not None else f"{_cell(r.a)} / {_cell(r.b)}"
        lines.append(f"| {a.name} vs {b.name} | {r.measure} | {val} | {r.tolerance} | {cell} |")
    if reasons:
        lines += ["", "Reasons:", ""] + [f"{k}. {why}" for k, why in enumerate(reasons, 1)]
    return lines + [""]


def _rates(protocols, dem) -> str:
    parts = []
    for s in dem:
        p = protocols[s.info["engine"]]
        txt = f"{s.name}: {p.rate:.3g} rad per time unit where contacts slide"
        if p.rate_elastic:
            txt += f", {p.rate_elastic:.3g} while every contact is below {p.elastic_ratio:g} of its Coulomb limit"
        parts.append(txt)
    return "; ".join(parts)


def what_was_compared(scene, protocols, dtheta, summary, models, dem) -> list:
    kw = next(iter(protocols.values())).kw_for(scene)
    model_txt = ("with the paper's **rigid walls**, and with **elastic walls** of the DEM's stiffness "
                 f"(k_w = {kw:g} k_n), so each DEM run is compared with the paper's model and with the model of the "
                 "same walls" if len(models) > 1 else
                 "with **fixed walls** (each wall particle moves with the wall point it touches; the contacts along a "
                 "wall carry no force and are left out of every measure)")
    return [
        "## What was compared",
        "",
        f"Scene: L = {scene.L} ({scene.n_sites} disks), mu = {scene.mu:g}, k_t = {scene.kt:g} k_n, "
        f"alpha0 = {scene.alpha0:g} deg, phi_g = {scene.phig:g} deg, walls {scene.walls}, "
        f"{scene.rotating}-wall rotating, theta 0 to {summary['theta_end']:g}.",
        "",
        f"- Model (`linmodel`, the paper's loop, dtheta = {dtheta:g}) {model_txt}.",
        "- DEM: " + "; ".join(f"{s.name} ({s.info.get('version')}), walls {s.walls}" for s in dem) + ". "
        "Settled frictionless under gravity, friction switched on with every shear force zero, the "
        f"{scene.rotating}-wall turned about the model's pivot. Wall rates: {_rates(protocols, dem)}.",
        "- Mapping: N = -F_n / (m g); T = F_t / (k_t m g) along xi_perp / eta_perp; U, V, Phi from the body "
        "displacements and rotations since the settled state; Psi - Psi0 = sgn (T - B_T dq) (eqs. (6)-(7)).",
        f"- Slipped set: abs(Psi - Psi0) > {M.SLIPPED_REL:.0%} of mu g_eta / k_t (the slip at the Coulomb limit "
        "of the least loaded eta contact), the same rule on both sides; Jaccard index of the two sets, "
        f">= {TOL['jaccard_early']} to theta = {TOL['jaccard_early_until']:g} and >= {TOL['jaccard_mid']} to "
        f"{TOL['jaccard_mid_until']:g}. Total slip and the share on eta contacts sum abs(Psi - Psi0) over the "
        "slipped set (a DEM's slip rebuilt from positions has a noise floor on every contact). Total slip within "
        f"{TOL['total_slip_rel']:.0%} and wall torque within "
        f"{TOL['torque_rel']:.0%} to theta = {TOL['slip_torque_until']:g}; at least {TOL['eta_share']:.0%} of the "
        f"slip on eta contacts; onset within {TOL['onset_rel']:.0%}.",
        f"- Zone orientation: slip increments over (theta - {TOL['orient_window']:g}, theta], eta contacts with at "
        f"least {M.ZONE_REL:g} of the window's largest increment, 8-neighbour clusters of at least "
        f"{M.ZONE_MIN_SIZE}, increment-weighted principal axis of the contact midpoints in the real geometry; "
        f"below {TOL['orient_max']:g} deg to eta on both sides from theta = {TOL['orient_from']:g}, means within "
        f"{TOL['orient_mean_diff']:g} deg.",
        "- Before the zones compete the model is deterministic and fields are compared contact by contact; "
        "later round-off alone moves individual fingers, so the late comparison uses robust measures. Past the "
        "first tension (model) or opened contact (DEM) the linear model has left its validity.",
        "",
    ]


def closing_sections(summary, figs) -> list:
    lines = ["## Figures", ""] + [f"- {k}: ![{k}]({v})" for k, v in figs.items()]
    waited = summary.get("dem_waited_seconds", {})
    lines += ["", "## Run times and versions", "", "| run | seconds (when it ran) | this request waited |", "|---|---|---|"]
    for k, v in summary["run_seconds"].items():
        w = waited.get(k)
        lines.append(f"| {k} | {v:.1f} | {'-' if w is None else f'{w:.1f}'} |")
    side = ("the engines ran side by side, one process each" if summary.get("engines_side_by_side")
            else "one engine" if len(waited) <= 1 else "the engines ran one after another")
    lines += ["", f"Whole comparison: {summary.get('total_seconds', 0.0):.1f} s of wall time ({side}; the model "
              "runs while the engines do). DEM runs are cached by a key of the scene, protocol, options, input files "
              "and post-processing code; a cached run shows the time it took when it ran, and this request's wait "
              "is then a few seconds.", ""]
    lines += [f"- {k}: {v}" for k, v in summary["engines"].items()]
    lines += [f"- Python packages: {describe(summary.get('environment'))} (the lock: `requirements-lock.txt`)"]
    lines += ["", "Every row of every pair (measure, theta, both values, difference, tolerance, pass) is in "
              "[rows.csv](rows.csv).", ""]
    return lines


def report_text(scene, protocols, dtheta, models, dem, results, figs, summary) -> str:
    lines = [f"# Model against DEM: {', '.join(s.name for s in dem)} (L = {scene.L}, mu = {scene.mu:g})", ""]
    lines += verdict_section(summary)
    lines += ["## Headline measures", "", "Difference (or the two values) and the verdict per pair; "
              "`-` where a row is reported only.", "", headline_table(results), ""]
    lines += ensemble_section(summary)
    lines += failures_section(results)
    lines += what_was_compared(scene, protocols, dtheta, summary, models, dem)
    lines += closing_sections(summary, figs)
    return "\n".join(lines)


README_BEGIN = "<!-- verdicts: generated by `make verdicts` from docs/results/*/summary.json -->"
README_END = "<!-- /verdicts -->"


def summary_label(s: dict) -> str:
    """How a comparison's scene is named in verdict tables and figures."""
    sc = s["scene"]
    return f"L = {sc['L']}, mu = {sc['mu']:g}" + (", fixed walls" if sc.get("walls") == "fixed" else "")


def verdict_markdown(summaries: dict) -> str:
    """The verdict table of several comparisons: ``{folder label: summary}`` -> markdown."""
    out = ["| scene | pair | asserted measures passing | run time of each side (s) |", "|---|---|---|---|"]
    for label, s in summaries.items():
        for c in s["comparisons"]:
            secs = [s.get("run_seconds", {}).get(side.lower()) for side in (c["a"], c["b"])]
            t = " / ".join(f"{x:.0f}" for x in secs if isinstance(x, (int, float)))
            out.append(f"| {label} | {c['a']} vs {c['b']} | {c['passed']} / {c['asserted']} | {t} |")
    return "\n".join(out)


def replace_readme_block(text: str, table: str) -> str:
    """``text`` with the part between the README markers replaced by ``table``."""
    a, b = text.index(README_BEGIN) + len(README_BEGIN), text.index(README_END)
    return text[:a] + "\n" + table + "\n" + text[b:]
