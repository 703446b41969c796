"""The comparison's report: the verdict and a dozen headline measures on top, the failing rows
with their reasons where known, what was compared, figures, times. Every row of every pair is
in ``rows.csv`` beside it. Every number and threshold in the text comes from the constants the
measures use (``compare.TOL``, ``measures.SLIPPED_REL``, ...); no cell holds a ``|``, so the
tables render in any CommonMark renderer with tables (GFM)."""
from __future__ import annotations

import csv
import io as _io
import json
import math
import re
from pathlib import Path

from linmodel.provenance import describe

from . import measures as M
from .compare import COVERAGE, FAIL, PASS, TOL, UNDETERMINED, _fmt

ROW_FIELDS = ["pair", "measure", "theta", "side_a", "side_b", "value_a", "value_b", "difference", "target", "u_a",
              "u_b", "u", "bound", "status", "tolerance", "pass", "difference_of_reference_runs",
              "value_a_of_reference_run", "value_b_of_reference_run"]
CLAIM_FIELDS = ["side", "claim", "theta", "value", "limit", "holds"]

# Measured explanations of rows, as data (explanations.json): which pairs, the scene (L, mu) they
# were measured on, a pattern of the measure's name, the range of the comparison error E they were
# measured over, and the text citing the measurement. An explanation is shown beside a row whose
# E lies in its range; it never changes a verdict.
EXPLANATIONS = Path(__file__).with_name("explanations.json")


def explanations() -> list:
    return json.loads(EXPLANATIONS.read_text())["explanations"]


def side_key(side) -> str:
    """A side's name in the explanations: its engine, or "model"."""
    return side.info.get("engine") or "model"


def explanation_for(pair: str, L: int, mu: float, measure: str, E) -> str | None:
    for e in explanations():
        lo, hi = e.get("range", (-math.inf, math.inf))
        if (pair in e["pairs"] and e["L"] == L and abs(e["mu"] - mu) < 1e-12 and re.search(e["measure"], measure)
                and isinstance(E, (int, float)) and lo <= E <= hi):
            return e["text"]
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
                            side_b=b.name, value_a=r.a, value_b=r.b, difference=r.diff, target=r.target,
                            u_a=r.u_a if r.asserted else None, u_b=r.u_b if r.asserted else None,
                            u=r.u if r.asserted else None, bound=r.bound, status=r.status, tolerance=r.tolerance,
                            difference_of_reference_runs=r.diff_ref,
                            value_a_of_reference_run=r.a_ref, value_b_of_reference_run=r.b_ref, **{"pass": "" if r.ok is None else r.ok}))
    return buf.getvalue()


def claims_csv(claims) -> str:
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CLAIM_FIELDS)
    w.writeheader()
    for c in claims:
        w.writerow(dict(side=c.side, claim=c.claim, theta=c.theta, value=c.value, limit=c.limit, holds=c.holds))
    return buf.getvalue()


def _headline_names(rows) -> list:
    """About a dozen rows that say the most: the onsets, the fields before them, the slipped sets
    at the end of each window, slip and torque at the last asserted theta, the zones' angle."""
    names = [r.measure for r in rows]
    pick = ["onset theta", "robust onset theta (a tenth of the first slip's row)", "initial N (rel. L2)"]
    pick += [n for n in names if n.startswith("pre-onset T")]
    for until in (TOL["jaccard_early_until"], TOL["jaccard_mid_until"]):
        j = [r for r in rows if r.measure.startswith("slipped set Jaccard") and r.theta is not None and r.theta <= until]
        pick += [j[-1].measure] if j else []
    for prefix in ("total slip", "eta share of slip"):
        c = [r for r in rows if r.measure.startswith(prefix) and r.asserted]
        pick += [c[-1].measure] if c else []
    pick += [n for n in names if n.startswith("wall torque") or n.startswith("mean zone angle")
             or n.startswith("first theta with tension")]
    return list(dict.fromkeys(n for n in pick if n in names))


def _status_cell(r) -> str:
    if not r.asserted:
        return ""
    return {PASS: " pass", FAIL: " **FAIL**", UNDETERMINED: " *not determined*"}[r.status]


def headline_table(results) -> str:
    names = _headline_names(results[0][2])
    head = "| measure | target | " + " | ".join(f"{a.name} vs {b.name}" for a, b, _, _ in results) + " |"
    out = [head, "|---|---|" + "---|" * len(results)]
    for n in names:
        cells, tol = [], ""
        for _, _, rows, _ in results:
            r = next((x for x in rows if x.measure == n), None)
            if r is None:
                cells.append("")
                continue
            tol = _cell(r.target) if r.target is not None else "reported"
            val = _cell(r.diff) if r.diff is not None else f"{_cell(r.a)} / {_cell(r.b)}"
            if r.asserted and r.u > 0:
                val += f" (2u {_cell(COVERAGE * r.u)})"
            cells.append(val + _status_cell(r))
        out.append(f"| {n} | {tol} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def verdict_section(summary) -> list:
    lines = ["## Verdict", "",
             f"Each asserted measure: its comparison error E against max(target, {COVERAGE:g} u), u the root sum of "
             "squares of both sides' measured standard uncertainties (ASME V&V 20); *not determined* where u exceeds "
             "the target (the sides themselves do not fix the measure), never counted as passing. E is of the sides' "
             "values, each the mean over the side's runs (for a field or a slipped set: the mean distance over every "
             "pair of a run of each side); the E of the two reference runs alone is in rows.csv "
             "(difference_of_reference_runs) and beside each row below that fails.", ""]
    for c in summary["comparisons"]:
        lines.append(f"- **{c['a']}** against **{c['b']}**: {c['passed']} pass, {c['failed']} fail, "
                     f"{c['undetermined']} not determined, of {c['asserted']} asserted measures.")
    model_pairs = [c for c in summary["comparisons"] if c["a"].startswith("model")]
    fails = sorted({r["measure"] for c in model_pairs for r in c["rows"] if r["status"] == FAIL})
    lines += ["", ("On this scene the model agrees with every engine within the combined uncertainty on every "
                   "measure that the sides determine." if not fails else
                   "**Finding**: the model disagrees with DEM beyond the combined uncertainty on "
                   + "; ".join(fails) + " (the rows below)."), ""]
    return lines


def uncertainty_section(summary) -> list:
    """Which variants measured each side's uncertainty."""
    v = summary.get("variants") or {}
    lines = ["## Each side's uncertainty", "",
             "Each side's standard uncertainty of a measure is the sample standard deviation of its value over "
             "the side and its variants (for fields and slipped sets: the RMS distance of each variant to the "
             "side, over sqrt(2)): the spread of one run, not of the mean, since most variants are systematic "
             "choices that averaging does not remove; a side without variants has u = 0 (not measured).", ""]
    for side, names in v.items():
        lines.append(f"- {side}: " + (", ".join(names) if names else "no variants (u = 0)"))
    return lines + [""]


def failures_section(results) -> list:
    """The rows that fail or are not determined, with the value tested against its bound and the
    measured explanation where one was measured over that value (written once, by number)."""
    bad = [(a, b, r) for a, b, rows, _ in results for r in rows if r.status in (FAIL, UNDETERMINED)]
    if not bad:
        return []
    lines = ["## Rows that fail or are not determined", "",
             "| pair | measure | side a | side b | E | E of the reference runs | target | u_a | u_b | max(target, 2u) "
             "| verdict | note |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    notes: list[str] = []
    for a, b, r in bad:
        why = explanation_for(f"{side_key(a)} vs {side_key(b)}", b.scene.L, b.scene.mu, r.measure, r.diff)
        cell = ""
        if why is not None:
            if why not in notes:
                notes.append(why)
            cell = f"[{notes.index(why) + 1}]"
        lines.append(f"| {a.name} vs {b.name} | {r.measure} | {_cell(r.a)} | {_cell(r.b)} | {_cell(r.diff)} | "
                     f"{_cell(r.diff_ref)} | {_cell(r.target)} | {_cell(r.u_a)} | {_cell(r.u_b)} | {_cell(r.bound)} | {r.status} | {cell} |")
    if notes:
        lines += ["", "Measured explanations (each measured over the range of E it is shown for; none changes a "
                  "verdict):", ""] + [f"{k}. {why}" for k, why in enumerate(notes, 1)]
    return lines + [""]


def claims_section(claims) -> list:
    """The paper's claims on each side, apart from the agreement between sides."""
    if not claims:
        return []
    by_side: dict = {}
    for c in claims:
        by_side.setdefault(c.side, []).append(c)
    lines = ["## The paper's claims, side by side", "",
             "Claims about each side, not an agreement between them: the first slip at the free surface, the slip "
             f"on eta contacts (share >= {TOL['eta_share']}), the zones along eta (within {TOL['orient_max']:g} "
             f"deg from theta = {TOL['orient_from']:g}). Every check is in claims.csv.", "",
             "| side | holds | does not hold | where it does not hold |", "|---|---|---|---|"]
    for side, cs in by_side.items():
        no = [c for c in cs if not c.holds]
        where = "; ".join(f"{c.claim}{'' if c.theta is None else f' at theta = {c.theta:g}'}: {_cell(c.value)}"
                          for c in no[:4]) + (" ..." if len(no) > 4 else "")
        lines.append(f"| {side} | {len(cs) - len(no)} | {len(no)} | {where or '-'} |")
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


def _history(protocols) -> str:
    """The DEM history's spacing (every engine's alike: one base protocol)."""
    p = next(iter(protocols.values()))
    txt = f"a history row every {p.history_dtheta:g}"
    if p.history_fine:
        a, b, per = p.history_fine
        txt += (f", every {p.history_dtheta / per:g} from theta {a:g} to {b:g} (around the model's onset, where "
                "the onsets are read off)")
    return txt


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
        f"{scene.rotating}-wall turned about the model's pivot. Wall rates: {_rates(protocols, dem)}; "
        f"{_history(protocols)}.",
        "- Mapping: N = -F_n / (m g); T = F_t / (k_t m g) along xi_perp / eta_perp; U, V, Phi from the body "
        "displacements and rotations since the settled state; Psi - Psi0 = sgn (T - B_T dq) (eqs. (6)-(7)).",
        f"- Slipped set: abs(Psi - Psi0) > {M.SLIPPED_REL:.0%} of mu g_eta / k_t (the slip at the Coulomb limit "
        "of the least loaded eta contact), the same rule on both sides; Jaccard index of the two sets, "
        f">= {TOL['jaccard_early']} to theta = {TOL['jaccard_early_until']:g} and >= {TOL['jaccard_mid']} to "
        f"{TOL['jaccard_mid_until']:g}. Total slip and the share on eta contacts sum abs(Psi - Psi0) over the "
        "slipped set (a DEM's slip rebuilt from positions has a noise floor on every contact). Total slip within "
        f"{TOL['total_slip_rel']:.0%} and wall torque within "
        f"{TOL['torque_rel']:.0%} to theta = {TOL['slip_torque_until']:g}; the shares of the slip on eta contacts "
        f"within {1 - TOL['eta_share']:.2g} (and at least {TOL['eta_share']:.0%} on each side, a claim); the onset "
        f"of the first contact and the robust onset (a tenth of the first slip's row) within {TOL['onset_rel']:.0%}.",
        f"- Zone orientation: slip increments over (theta - {TOL['orient_window']:g}, theta], eta contacts with at "
        f"least {M.ZONE_REL:g} of the window's largest increment, 8-neighbour clusters of at least "
        f"{M.ZONE_MIN_SIZE}, increment-weighted principal axis of the contact midpoints in the real geometry; "
        "clusters closer in angle to the free surface than to eta (a front parallel to the surface) are left out "
        "of the zones' angle and their share reported. From theta = "
        f"{TOL['orient_from']:g} the two sides' zone angles agree within {TOL['orient_mean_diff']:g} deg per window "
        f"and in the mean; the paper's claim, zones within {TOL['orient_max']:g} deg of eta, is checked on each side "
        "(claims).",
        "- Before the zones compete the model is deterministic and fields are compared contact by contact; "
        "later round-off alone moves individual fingers, so the late comparison uses robust measures. Past the "
        "first tension (model) or opened contact (DEM) the linear model has left its validity.",
        "",
    ]


def run_time(row: dict) -> str:
    """One run's seconds for the run-time table; a lower bound is said as one."""
    if row.get("untimed_segments"):
        return f"at least {row['seconds']:.1f}"
    return f"{row['seconds']:.1f}"


def closing_sections(summary, figs) -> list:
    lines = ["## Figures", ""] + [f"- {k}: ![{k}]({v})" for k, v in figs.items()]
    waited = summary.get("dem_waited_seconds", {})
    lines += ["", "## Run times and versions", ""]
    if summary.get("each_run_seconds"):  # every run the verdict used, variants included
        lines += ["| side | run | seconds (when it ran) | segments |", "|---|---|---|---|"]
        lines += [f"| {r['side']} | {r['run']} | {run_time(r)} | {r.get('segments', 1)} |"
                  for r in summary["each_run_seconds"]]
        lines += ["", "A run stopped and resumed from its checkpoint has more than one segment; its time is that "
                  "of all of them (\"at least\": a segment killed outright could not note its own)."]
    else:  # a summary from before the variants' times were kept
        lines += ["| run | seconds (when it ran) | this request waited |", "|---|---|---|"]
        for k, v in summary["run_seconds"].items():
            w = waited.get(k)
            lines.append(f"| {k} | {v:.1f} | {'-' if w is None else f'{w:.1f}'} |")
    jobs = summary.get("dem_jobs")
    side = (f"{jobs} DEM process{'es' if jobs > 1 else ''} at once over every engine's runs" if jobs
            else "the engines ran side by side, one process each" if summary.get("engines_side_by_side")
            else "one engine" if len(waited) <= 1 else "the engines ran one after another")
    split = ""
    if summary.get("model_side_seconds") is not None and summary.get("engines_seconds") is not None:
        split = (f" The model side (every model run) took {summary['model_side_seconds']:.1f} s "
                 f"of it, the DEM side {summary['engines_seconds']:.1f} s (this request's wait for every engine run).")
    lines += ["", f"Whole comparison: {summary.get('total_seconds', 0.0):.1f} s of wall time ({side}; the model "
              "runs while the engines do)." + split + " DEM runs are cached by a key of the scene, protocol, options, input files "
              "and post-processing code; a cached run shows the time it took when it ran, and this request's wait "
              "is then a few seconds.", ""]
    driving = summary.get("driving", {})
    lines += [f"- {k}: {v}" + (f"; its wall {driving[k]}" if driving.get(k) else "") for k, v in summary["engines"].items()]
    lines += [f"- Python packages: {describe(summary.get('environment'))} (the lock: `requirements-lock.txt`)"]
    lines += ["", "Every row of every pair (measure, theta, both values, difference, tolerance, pass) is in "
              "[rows.csv](rows.csv).", ""]
    return lines


def report_text(scene, protocols, dtheta, models, dem, results, figs, summary, claims=()) -> str:
    lines = [f"# Model against DEM: {', '.join(s.name for s in dem)} (L = {scene.L}, mu = {scene.mu:g})", ""]
    lines += verdict_section(summary)
    lines += ["## Headline measures", "", "The comparison error E (or the two values), the expanded uncertainty 2u "
              "where it was measured, and the verdict per pair; no verdict where a row is reported only.", "",
              headline_table(results), ""]
    lines += uncertainty_section(summary)
    lines += failures_section(results)
    lines += claims_section(claims)
    lines += what_was_compared(scene, protocols, dtheta, summary, models, dem)
    lines += closing_sections(summary, figs)
    return "\n".join(lines)


README_BEGIN = "<!-- verdicts: generated by `make verdicts` from docs/results/*/summary.json -->"
README_END = "<!-- /verdicts -->"


def summary_label(s: dict) -> str:
    """How a comparison's scene is named in verdict tables and figures."""
    sc = s["scene"]
    vv20 = any("undetermined" in c for c in s.get("comparisons", []))  # decided by the V&V 20 rule
    return (f"L = {sc['L']}, mu = {sc['mu']:g}" + (", fixed walls" if sc.get("walls") == "fixed" else "")
            + (", V&V 20" if vv20 else ""))


def folder_label(folder, s: dict) -> str:
    """``summary_label`` of the comparison in ``folder``, with the sweep named for a sweep's scene
    (``SWEEP/scenes/ROW``): a sweep row and a single comparison of the same scene stay apart."""
    folder = Path(folder)
    label = summary_label(s)
    return f"{label}, {folder.parent.parent.name}" if folder.parent.name == "scenes" else label


def verdict_markdown(summaries: dict) -> str:
    """The verdict table of several comparisons: ``{folder label: summary}`` -> markdown. A report
    made before the V&V 20 verdict (no ``undetermined`` count: fixed tolerances, no measured
    uncertainty) says so in its rule column and has no not-determined count; one made before E
    was taken over every run of each side (its rows have no ``diff_ref``) says "E of the
    reference runs"."""
    out = ["| scene | pair | rule | pass | fail | not determined | of asserted | run time of each side (s) |",
           "|---|---|---|---|---|---|---|---|"]
    for label, s in summaries.items():
        for c in s["comparisons"]:
            secs = [s.get("run_seconds", {}).get(side.lower()) for side in (c["a"], c["b"])]
            t = " / ".join(f"{x:.0f}" for x in secs if isinstance(x, (int, float)))
            vv20 = "undetermined" in c
            rule = (("V&V 20, E of every run" if any("diff_ref" in r for r in c["rows"])
                     else "V&V 20, E of the reference runs") if vv20 else "fixed tolerances")
            out.append(f"| {label} | {c['a']} vs {c['b']} | {rule} | {c['passed']} | "
                       f"{c.get('failed', c['asserted'] - c['passed'])} | {c['undetermined'] if vv20 else '-'} | "
                       f"{c['asserted']} | {t} |")
    return "\n".join(out)


def findings_markdown(summaries: dict) -> str:
    """Every failing row of the comparisons decided by the V&V 20 rule: scene, pair, measure, both
    sides' values, the comparison error E and the bound it exceeds (``max(target, 2 u)``). A
    failing row is a finding (the sides disagree beyond their measured uncertainty), not a defect;
    the reports decided by fixed tolerances have no measured uncertainty and are left out."""
    out = ["| scene | pair | measure | side a | side b | E | bound max(target, 2u) |", "|---|---|---|---|---|---|---|"]
    for label, s in summaries.items():
        for c in s["comparisons"]:
            if "undetermined" not in c:
                continue
            for r in c["rows"]:
                if r.get("status") == "fail":
                    out.append(f"| {label} | {c['a']} vs {c['b']} | {r['measure']} | {_cell(r['a'])} | {_cell(r['b'])} | "
                               f"{_cell(r['diff'])} | {_cell(r['bound'])} |")
    return "\n".join(out) if len(out) > 2 else "No row of a V&V 20 report fails."


def readme_block(summaries: dict) -> str:
    """What `make verdicts` writes between the README's markers: the verdict table, then the
    findings (``findings_markdown``)."""
    return (verdict_markdown(summaries) + "\n\nThe failing rows of the reports decided by V&V 20, each a finding "
            "(E relative for onsets, slips and torques, in degrees for angles):\n\n" + findings_markdown(summaries))


def replace_readme_block(text: str, table: str) -> str:
    """``text`` with the part between the README markers replaced by ``table``."""
    a, b = text.index(README_BEGIN) + len(README_BEGIN), text.index(README_END)
    return text[:a] + "\n" + table + "\n" + text[b:]
