"""Every figure the project draws comes out without layout defects, and the checker finds them.

The figures are drawn by the project's own functions on small inputs (model runs at L = 12-16
with dtheta = 1e-3; the comparison figures from two model runs standing in for model and DEM;
the reduced-model, ladder and sweep figures from the committed CSVs), each written through
``linmodel.infra.save_figure``, which refuses a figure that ``linmodel.figcheck`` finds a text
off the canvas or on top of another in. A recorder around it also proves that every figure went
through the check (a bare ``savefig`` would not be recorded).
"""
import importlib.util
import math
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import linmodel  # noqa: E402
from comparisons import figures as F  # noqa: E402
from comparisons import sweep as S  # noqa: E402
from comparisons.compare import compare_sides, verdict  # noqa: E402
from comparisons.sides import model_side  # noqa: E402
from linmodel import infra  # noqa: E402
from linmodel.figcheck import FigureLayoutError, layout_problems  # noqa: E402
from linmodel.figures import FIGURES, make_figures  # noqa: E402
from linmodel.outdir import OutputFolder  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
DTHETA = 1e-3
# past orient_from + orient_window: the orientation figure then has windows and zone clusters
THETA_END = 16


def _load(path, monkeypatch):
    """A script of benchmarks/ or examples/ as a module, its folder on the path as when it runs."""
    monkeypatch.syspath_prepend(str(path.parent))
    spec = importlib.util.spec_from_file_location(f"figtest_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def saved(monkeypatch):
    """The files written through ``infra.save_figure`` during a test (the check runs inside it),
    each with its figure: path -> figure."""
    figs = {}
    original = infra.save_figure

    def recording(fig, path, **kw):
        original(fig, path, **kw)
        figs[Path(path)] = fig

    monkeypatch.setattr(infra, "save_figure", recording)
    return figs


def _names(saved):
    return sorted(p.name for p in saved if p.exists())


def _figure(saved, name):
    (fig,) = [f for p, f in saved.items() if p.name == name]
    return fig


def _legend_texts(fig):
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def _run(L, theta_end=THETA_END, **scene):
    return linmodel.simulate(linmodel.Scene(L=L, **scene), theta_end=theta_end, dtheta=DTHETA,
                             snapshots=[float(t) for t in range(0, int(theta_end) + 1)], progress=False)


@pytest.fixture(scope="module")
def pair():
    """Model against a stand-in engine (the model with elastic walls) at mu = 0.1, where the onset
    is earliest in the run, and their comparison."""
    a = model_side(_run(12, mu=0.1), "model, rigid walls")
    b = model_side(_run(12, mu=0.1, kw=100.0), "stand-in engine")
    rows, det = compare_sides(a, b)
    return a, b, rows, det


# --- the checker against known defects -------------------------------------------------------------
def _clean_figure():
    fig, ax = plt.subplots(figsize=(4, 3), layout="constrained")
    ax.plot([0, 1], [0, 1])
    ax.set_title("a title")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    return fig, ax


def test_figcheck_passes_a_clean_figure():
    """No false alarm: a plain figure with a title and both axis labels has no defect."""
    fig, _ = _clean_figure()
    assert layout_problems(fig, dpi=100) == []
    plt.close(fig)


def test_figcheck_finds_overlapping_tick_labels():
    """Twelve long x tick labels on a 4-inch axis run into each other, and the checker says so."""
    fig, ax = _clean_figure()
    ax.set_xticks(np.linspace(0, 1, 12), [f"label {k}" for k in range(12)])
    problems = layout_problems(fig, dpi=100)
    assert any("x tick labels" in p and "overlap" in p for p in problems), problems
    plt.close(fig)


def test_figcheck_finds_a_title_off_the_canvas():
    """A title lifted above the figure's top edge is reported as leaving the canvas."""
    fig, ax = _clean_figure()
    ax.set_title("a title pushed above the top edge", y=1.6)
    problems = layout_problems(fig, dpi=100)
    assert any(p.startswith("title 'a title pushed") and "leaves the canvas" in p for p in problems), problems
    plt.close(fig)


def test_figcheck_finds_a_label_on_the_tick_labels():
    """A y label pulled onto its axis' tick labels is reported as overlapping them."""
    fig, ax = _clean_figure()
    ax.set_ylabel("a y label as long as two ticks' spacing")
    ax.yaxis.labelpad = -15  # drawn onto the axis' own tick labels
    problems = layout_problems(fig, dpi=100)
    assert any("axis label 'a y label" in p and "overlaps y tick label" in p for p in problems), problems
    plt.close(fig)


def test_save_figure_refuses_a_defective_figure_and_writes_nothing(tmp_path):
    """``save_figure`` raises naming the text that leaves the canvas, and leaves no file behind."""
    fig, ax = _clean_figure()
    fig.text(1.05, 0.5, "beside the canvas")
    with pytest.raises(FigureLayoutError, match="beside the canvas.*leaves the canvas"):
        infra.save_figure(fig, tmp_path / "broken.png", dpi=100)
    assert list(tmp_path.iterdir()) == []
    plt.close(fig)


# --- every figure of the project --------------------------------------------------------------------
# the files that draw a figure, each rendered by a test below; a new one must be added there
DRAWN_BY_TESTS = {"linmodel/figures.py", "examples/ex02_slip_map.py", "comparisons/figures.py",
                  "benchmarks/reduced_figures.py", "benchmarks/bench_model.py", "benchmarks/bench_insensitivity.py"}


def test_every_file_that_writes_a_figure_is_rendered_here():
    """The project's .py files calling ``save_figure`` or ``savefig`` (``infra``, the writer
    itself, aside) are exactly those whose figures the tests below draw."""
    writes = re.compile(r"\b(save_figure|savefig)\(")
    sources = [p for p in ROOT.rglob("*.py")
               if not any(part.startswith(".") or part in ("tests", "build") for part in p.relative_to(ROOT).parts)]
    found = {p.relative_to(ROOT).as_posix() for p in sources if writes.search(p.read_text(encoding="utf-8"))}
    assert found - {"linmodel/infra.py"} == DRAWN_BY_TESTS


def test_the_paper_figures_3abc_and_4_have_no_layout_defects(tmp_path, saved):
    """``linmodel.figures.make_figures`` at L = 16 writes all four PNGs through the check."""
    make_figures(tmp_path, L=16, dtheta=DTHETA, theta=8.0, progress=False)
    assert _names(saved) == sorted(f"{n}.png" for n in FIGURES)


def test_the_slip_map_example_has_no_layout_defects(tmp_path, saved, monkeypatch, capsys):
    """examples/ex02_slip_map.py at L = 16 writes its map through the check."""
    _load(ROOT / "examples" / "ex02_slip_map.py", monkeypatch).main(out=str(tmp_path / "ex02.png"), L=16, theta=8.0)
    capsys.readouterr()
    assert _names(saved) == ["ex02.png"]


def test_the_comparison_report_figures_have_no_layout_defects(tmp_path, saved, pair):
    """The report's slip and N maps, histories and orientation plot of a model pair pass the check."""
    a, b, rows, det = pair
    with OutputFolder(tmp_path / "report", "figure test") as folder:
        F.report_figures(folder, [a, b], [pair], snaps=list(a.thetas))
    assert _names(saved) == sorted(F.REPORT_FIGURES)


def test_the_histories_give_the_onset_at_low_mu_a_third_of_an_axis(tmp_path, saved, pair):
    """At mu = 0.1 the onset comes in the first few percent of the run: one panel spans a few
    onsets, so that the rise of the Coulomb ratio can be read."""
    a, b, _, _ = pair
    F.histories([a, b], tmp_path / "histories.png")
    latest = max(a.onset, b.onset)
    assert latest / THETA_END < 0.05
    assert max(latest / ax.get_xlim()[1] for ax in _figure(saved, "histories.png").axes) > 1 / 3


def test_the_orientation_plot_names_its_cluster_markers_and_its_cut_off(tmp_path, saved, pair):
    """The grey per-cluster markers have a legend entry, and the claim's 25-degree line is called a
    cut-off (it decides the claim, it is no tolerance between sides)."""
    a, b, _, det = pair
    F.orientation([det["orientation"]["a"], det["orientation"]["b"]], tmp_path / "orientation.png", [a.name, b.name])
    legend = " ".join(_legend_texts(_figure(saved, "orientation.png")))
    assert "zone cluster" in legend and "cut-off" in legend and "tolerance" not in legend


def test_the_verdict_figure_has_no_layout_defects(tmp_path, saved, pair):
    """The verdict grid passes the check with two pairs (the narrowest) and with a dozen scenes of
    five pairs, sweep rows among them (as many as docs/verdicts.png)."""
    a, b, rows, _ = pair
    comparison = dict(a=a.name, b=b.name, **verdict(rows))
    scenes = ["L = 100, mu = 0.1", "L = 100, mu = 0.5", "L = 30", "L = 10, mu = 0.5, fixed walls, V&V 20"]
    narrow = {label: dict(comparisons=[comparison, dict(comparison, b="another engine")]) for label in scenes}
    F.verdict_figure(narrow, tmp_path / "verdicts.png")
    wide = {label: dict(comparisons=[dict(comparison, b=f"engine {k}") for k in range(5)])
            for label in scenes + [f"L = 30, mu = {mu:g}, sweep_mu" for mu in (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)]}
    F.verdict_figure(wide, tmp_path / "verdicts_wide.png")
    assert _names(saved) == ["verdicts.png", "verdicts_wide.png"]


def _sweep_rows(mus):
    defaults = {**{k: getattr(linmodel.Scene(), k) for k in S.SCENE_COLUMNS}, **S.RUN_DEFAULTS}
    return [dict(defaults, index=n, error=None, L=12, mu=mu, theta_end=float(THETA_END), dtheta=DTHETA)
            for n, mu in enumerate(mus, start=1)]


def test_the_sweep_trend_figure_of_model_runs_has_no_layout_defects(tmp_path, saved):
    """A sweep's trend figure, from the results table of two mu values (model pairs as in a
    sweep's rows), passes the check."""
    done = []
    for row in _sweep_rows((0.1, 0.5)):
        a = model_side(_run(12, mu=row["mu"]), "model, rigid walls")
        b = model_side(_run(12, mu=row["mu"], kw=100.0), "stand-in engine")
        result = (a, b, *compare_sides(a, b))
        done.append(dict(row=row, error=None, measures=S.measures_of(row, [a], [result])))
    with OutputFolder(tmp_path / "sweep", "figure test") as folder:
        figs = S.trend_figures_of(S.results_frame(done), folder.record)
    assert figs == {"mu": "trend_mu.png"} and _names(saved) == ["trend_mu.png"]


def test_the_committed_sweep_trend_figure_redraws_stating_L_and_each_engines_total_slip(tmp_path, saved):
    """docs/results/sweep_mu/trend_mu.png drawn again from its results.csv passes the check, says
    the L every row shares, and has a total-slip line for every engine beside the model's."""
    df = pd.read_csv(ROOT / "docs" / "results" / "sweep_mu" / "results.csv")
    figs = S.trend_figures_of(df, lambda name: tmp_path / name)
    assert figs == {"mu": "trend_mu.png"} and _names(saved) == ["trend_mu.png"]
    fig = _figure(saved, "trend_mu.png")
    (L,) = df["L"].unique()
    assert any(f"L = {L}," in t.get_text() for t in fig.texts)  # the suptitle
    engines = {p.split(" vs ")[1] for p in df["pair"] if p.startswith("model, rigid walls vs ")}
    slip_axes = [ax for ax in fig.axes if ax.get_ylabel().startswith("total slip")]
    assert engines and {ln.get_label() for ax in slip_axes for ln in ax.get_lines()} >= engines


def test_the_reduced_model_figures_from_the_committed_csvs_have_no_layout_defects(tmp_path, saved, monkeypatch):
    """benchmarks/reduced_figures.py redraws the five figures of docs/reduced_model.md through the check."""
    made = _load(ROOT / "benchmarks" / "reduced_figures.py", monkeypatch).make_figures(RESULTS, tmp_path)
    assert _names(saved) == sorted(p.name for p in made) == ["full_stability.png", "limit.png", "migration.png",
                                                              "stability_threshold.png", "zone_field.png"]


def test_the_error_against_time_figure_from_the_committed_ladder_has_no_layout_defects(tmp_path, saved, monkeypatch,
                                                                                       capsys):
    """benchmarks/bench_model.py's error_vs_time.png, from the committed bench_ladder.csv, passes."""
    bench = _load(ROOT / "benchmarks" / "bench_model.py", monkeypatch)
    ladder = pd.read_csv(RESULTS / "bench_ladder.csv", comment="#")
    rows = [{k: v for k, v in r.items() if not (isinstance(v, float) and math.isnan(v))}
            for r in ladder.to_dict("records")]
    bench.plot_ladder(rows, tmp_path / "error_vs_time.png")
    capsys.readouterr()
    assert _names(saved) == ["error_vs_time.png"]


def test_the_insensitivity_figure_has_no_layout_defects(tmp_path, saved, monkeypatch, capsys):
    """benchmarks/bench_insensitivity.py's figure, from short L = 12 runs (an ensemble of three and
    two variants), passes the check."""
    bench = _load(ROOT / "benchmarks" / "bench_insensitivity.py", monkeypatch)
    rows = []
    for label, kind, scene, dtheta, seed in bench.runs(12, 2, DTHETA, 2 * DTHETA)[:5]:
        m = bench.measure(scene, dtheta, seed, theta_end=6.0)
        rows.append(dict(L=scene.L, run=label, kind=kind, **m))
    bench.figure(rows, tmp_path / "insensitivity.png")
    capsys.readouterr()
    assert _names(saved) == ["insensitivity.png"]


def test_the_slip_maps_of_three_sides_keep_the_last_colorbar_label_clear_of_the_edge(tmp_path, saved):
    """ENGINE=all at L = 10: three sides, two difference rows, six columns, tick labels such as
    -0.75 and 0.0004. Constrained layout alone left the last colorbar's label 5 px inside the
    canvas on these stand-ins and 6 px outside it on the real engines' fields (``make compare
    L=10 ENGINE=all`` stopped on it); the maps keep a right margin of their own (1% of the width)."""
    import dataclasses

    a = model_side(_run(10, theta_end=20), "model, rigid walls")
    rng = np.random.default_rng(1)
    scale = {2.0: 4e-4, 4.0: 0.015, 8.0: 0.05, 12.0: 0.15, 16.0: 0.25, 20.0: 0.75}

    def shifted(name):  # a stand-in engine whose slip differs from the model's by up to scale[theta]
        noise = {t: scale.get(t, 0.0) * rng.uniform(-1, 1, a.at(0.0)["dPsi"].size) for t in a.thetas}
        return dataclasses.replace(a, name=name, _cache={},
                                   fields=lambda th: dict(a.at(th), dPsi=a.at(th)["dPsi"] + noise[th]))

    F.slip_maps([a, shifted("YADE"), shifted("LIGGGHTS")], sorted(scale), tmp_path / "slip_maps.png")
    fig = _figure(saved, "slip_maps.png")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig.set_dpi(F.DPI)  # as it was saved (it is closed: a canvas of its own to draw it again)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    right = fig.axes[-1].yaxis.label.get_window_extent(canvas.get_renderer()).x1
    assert fig.bbox.width - right >= 10.0, (right, fig.bbox.width)
