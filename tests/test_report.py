"""The comparison report renders as markdown tables in a CommonMark renderer with tables, says
what the code does (its thresholds come from the constants the measures use), and rows.csv
holds every row of every pair."""
import csv
import dataclasses
import io

import pytest
from markdown_it import MarkdownIt

import linmodel
from comparisons import measures as M
from comparisons import report as R
from comparisons.compare import FAIL, TOL, compare_sides, verdict
from comparisons.sides import model_side
from dem_reference import Protocol


@pytest.fixture(scope="module")
def pair():
    """Two model runs standing in for model and DEM (no engine needed for the report's form)."""
    a = model_side(linmodel.simulate(linmodel.Scene(L=12), theta_end=6, dtheta=1e-3, snapshots=[0, 1, 2, 3, 4, 5, 6]),
                   "model, rigid walls")
    b = model_side(linmodel.simulate(linmodel.Scene(L=12, kw=100.0), theta_end=6, dtheta=1e-3,
                                     snapshots=[0, 1, 2, 3, 4, 5, 6]), "stand-in engine")
    b.info.update(engine="standin", version="stand-in 1.0")
    rows, det = compare_sides(a, b)
    summary = dict(theta_end=6.0, comparisons=[dict(a=a.name, b=b.name, walls_a=a.walls, walls_b=b.walls,
                                                    **verdict(rows), rows=[r.as_dict() for r in rows])],
                   run_seconds={"a": 1.0}, engines={"standin": "stand-in 1.0"})
    return a, b, rows, det, summary


def _with_status(rows, chosen, status):
    return [dataclasses.replace(r, status=status) if r in chosen else r for r in rows]


def _explain(monkeypatch, entries):
    monkeypatch.setattr(R, "explanations", lambda: entries)


def _text(pair, **kw):
    a, b, rows, det, summary = pair
    return R.report_text(linmodel.Scene(L=12), {"standin": Protocol()}, 1e-3, [a], [b], [(a, b, rows, det)],
                         {"slip maps": "slip_maps.png"}, summary)


def _tables(md):
    """Each rendered table as (header cells, [row cells]) from markdown-it's token stream."""
    tokens = MarkdownIt("commonmark").enable("table").parse(md)
    tables, cur, row = [], None, None
    for t in tokens:
        if t.type == "table_open":
            cur = []
        elif t.type == "tr_open":
            row = []
        elif t.type == "inline" and row is not None:
            row.append(t.content)
        elif t.type == "tr_close":
            cur.append(row)
            row = None
        elif t.type == "table_close":
            tables.append(cur)
    return tables


def test_every_table_row_renders_with_all_its_cells(pair):
    md = _text(pair)
    tables = _tables(md)
    assert len(tables) >= 2  # headline measures, run times
    expected_rows = md.count("\n|") - 2 * len(tables)  # minus header and delimiter rows
    assert sum(len(t) - 1 for t in tables) == expected_rows  # no row lost by the parser
    for t in tables:
        width = len(t[0])
        assert all(len(r) == width for r in t), t
    headline = tables[0]
    assert headline[0][:2] == ["measure", "target"]
    tols = {r[0]: r[1] for r in headline[1:]}
    assert float(tols["onset theta"]) == TOL["onset_rel"]


def test_the_text_takes_its_thresholds_from_the_code(pair, monkeypatch):
    assert f"{M.SLIPPED_REL:.0%} of mu g_eta / k_t" in _text(pair)
    monkeypatch.setattr(M, "SLIPPED_REL", 0.07)
    monkeypatch.setitem(TOL, "jaccard_early_until", 7.0)
    md = _text(pair)
    assert "7% of mu g_eta / k_t" in md and "to theta = 7 and" in md and "5% of mu g_eta" not in md
    monkeypatch.setitem(TOL, "orient_max", 33.0)
    assert "within 33 deg" in _text(pair)


def test_rows_csv_holds_every_row(pair):
    a, b, rows, det, _ = pair
    table = list(csv.DictReader(io.StringIO(R.rows_csv([(a, b, rows, det)]))))
    assert len(table) == len(rows) and set(R.ROW_FIELDS) == set(table[0])
    assert [t["measure"] for t in table] == [r.measure for r in rows]
    asserted = [t for t in table if t["pass"] != ""]
    assert len(asserted) == sum(r.ok is not None for r in rows)


def _fail_table(md):
    return next((t for t in _tables(md) if t[0][-1] == "note"), None)


def test_failing_rows_are_listed_with_the_tested_value_and_an_explanation_only_where_it_was_measured(pair, monkeypatch):
    a, b, rows, det, summary = pair
    bad = next(r for r in rows if r.measure == "onset theta")
    rows = _with_status(rows, [bad], FAIL)
    pair_name = f"{R.side_key(a)} vs {R.side_key(b)}"
    E = bad.diff
    _explain(monkeypatch, [
        dict(pairs=[pair_name], L=12, mu=0.5, measure="^onset theta$", range=[E - 1e-3, E + 1e-3],
             text="measured: a stand-in explanation"),
        dict(pairs=[pair_name], L=30, mu=0.5, measure=".", text="measured at another size: not this one"),
        dict(pairs=[pair_name], L=12, mu=0.1, measure=".", text="measured at another mu: not this one"),
        dict(pairs=["yade vs liggghts"], L=12, mu=0.5, measure=".", text="another pair: not this one")])
    md = R.report_text(linmodel.Scene(L=12), {"standin": Protocol()}, 1e-3, [a], [b], [(a, b, rows, det)], {},
                       summary)
    fail = _fail_table(md)
    assert fail and fail[1][1] == "onset theta" and fail[1][10] == FAIL
    assert float(fail[1][4]) == pytest.approx(E, rel=1e-3)  # the value tested against the bound
    assert fail[0][5] == "E of the reference runs" and float(fail[1][5]) == pytest.approx(bad.diff_ref, rel=1e-3)
    assert fail[1][-1] == "[1]" and "\n1. measured: a stand-in explanation" in md
    # measured over another range of E: not shown
    _explain(monkeypatch, [dict(pairs=[pair_name], L=12, mu=0.5, measure="^onset theta$", range=[E + 1, E + 2],
                                text="measured elsewhere")])
    md = R.report_text(linmodel.Scene(L=12), {"standin": Protocol()}, 1e-3, [a], [b], [(a, b, rows, det)], {},
                       summary)
    assert _fail_table(md)[1][-1] == "" and "measured elsewhere" not in md


def test_an_explanation_shared_by_failing_rows_is_written_once_and_changes_no_verdict(pair, monkeypatch):
    a, b, rows, det, summary = pair
    asserted = [r for r in rows if r.asserted][:3]
    rows = _with_status(rows, asserted, FAIL)
    pair_name = f"{R.side_key(a)} vs {R.side_key(b)}"
    why = "measured: one explanation for every row"
    _explain(monkeypatch, [dict(pairs=[pair_name], L=12, mu=0.5, measure=".", text=why)])
    md = R.report_text(linmodel.Scene(L=12), {"standin": Protocol()}, 1e-3, [a], [b], [(a, b, rows, det)], {},
                       summary)
    fail = _fail_table(md)
    assert [row[1] for row in fail[1:]] == [r.measure for r in asserted]
    assert all(row[-1] == "[1]" and row[10] == FAIL for row in fail[1:])
    assert md.count(why) == 1 and f"1. {why}" in md
    assert verdict(rows)["failed"] == 3  # explained, still failed


def test_the_report_says_where_the_dem_history_is_finer(pair):
    a, b, rows, det, summary = pair
    plain = _text(pair)
    assert "a history row every 0.02." in plain and "around the model's onset" not in plain
    fine = R.report_text(linmodel.Scene(L=12), {"standin": Protocol(history_fine=(0.48, 0.6, 10))}, 1e-3, [a], [b],
                         [(a, b, rows, det)], {"slip maps": "slip_maps.png"}, summary)
    assert "a history row every 0.02, every 0.002 from theta 0.48 to 0.6 (around the model's onset" in fine


@pytest.mark.parametrize("extra, said", [
    (dict(dem_jobs=2, engines_side_by_side=True), "(2 DEM processes at once over every engine's runs;"),
    (dict(dem_jobs=1, engines_side_by_side=True), "(1 DEM process at once over every engine's runs;"),
    (dict(dem_jobs=None, engines_side_by_side=True), "(the engines ran side by side, one process each;"),
])
def test_the_run_times_say_how_the_dem_runs_were_scheduled(extra, said):
    summary = dict(total_seconds=10.0, engines={}, dem_waited_seconds={"yade": 1.0, "liggghts": 1.0},
                   run_seconds={"yade": 1.0, "liggghts": 1.0}, **extra)
    assert said in " ".join(R.closing_sections(summary, {}))


def test_run_times_say_how_each_engines_wall_met_the_rows(pair):
    """The versions list gives each engine's driving from the summary (a report made before a
    change of the driving has none, and says nothing of it)."""
    a, b, rows, det, summary = pair
    with_driving = dict(summary, driving={"standin": "turns in whole steps"})
    md = R.report_text(linmodel.Scene(L=12), {"standin": Protocol()}, 1e-3, [a], [b], [(a, b, rows, det)],
                       {"slip maps": "slip_maps.png"}, with_driving)
    assert "- standin: stand-in 1.0; its wall turns in whole steps" in md
    assert "- standin: stand-in 1.0\n" in _text(pair)
