"""The one cache layer (linmodel.cache): every kind of damaged entry is rebuilt with one line,
never reused, and a build is put in place only when it is complete. Checked on the entries that
need no engine: a sweep's model runs and the model's round-off ensemble (the DEM's entries go
through the same functions; tests/test_dem_engines.py damages those with an engine)."""
import shutil
from pathlib import Path

import pytest

from comparisons.sweep import model_task
from comparisons.variants import ModelRun, run_model
from linmodel import Scene, load_run
from linmodel import cache as C


def _edit_history(e):
    p = e / "history.csv"
    lines = p.read_text().splitlines()
    lines[2] = lines[2].replace(lines[2].split(",")[1], "12345", 1)
    p.write_text("\n".join(lines) + "\n")


def _truncate_state(e):
    p = next(e.rglob("state.npz"))
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


DAMAGE = {
    "edited": _edit_history,
    "truncated": _truncate_state,
    "missing": lambda e: next(e.rglob("state.npz")).unlink(),
    "manifest emptied": lambda e: (e / C.MANIFEST).write_text("{}"),
    "manifest gone": lambda e: (e / C.MANIFEST).unlink(),
    "extra file": lambda e: (e / "stray.txt").write_text("x"),
    "replaced by a file": lambda e: (shutil.rmtree(e), e.write_text("not a folder")),
}


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_a_damaged_model_entry_is_rebuilt_with_one_line(tmp_path, capfd, kind):
    args = (Scene(L=6).to_dict(), 2.0, 1e-3, "fast", str(tmp_path / "model"))
    first = model_task(*args)
    assert not first["cached"] and model_task(*args)["cached"]
    entry = tmp_path / "model" / first["path"].rsplit("/", 1)[-1]
    want = load_run(entry).history
    capfd.readouterr()
    DAMAGE[kind](entry)
    assert C.damage(entry) is not None
    again = model_task(*args)
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert not again["cached"] and C.damage(entry) is None
    assert len(err) == 1 and "damaged" in err[0] and "rebuilding" in err[0], err
    assert load_run(entry).history.equals(want)  # the rebuilt entry is the same run
    assert not list((tmp_path / "model").glob(C.BUILDING + "*"))


@pytest.mark.parametrize("kind", ["edited", "truncated", "manifest emptied", "replaced by a file"])
def test_a_damaged_variant_run_of_a_comparison_is_rebuilt_not_reused(tmp_path, capfd, kind):
    """The comparison's model runs (its variants among them) are cache entries too."""
    run = ModelRun("model, turned contacts", Scene(L=8), 2e-3, direction_perturbation=1e-6, seed=1)
    path = Path(run_model(run, 3.0, [1.0, 2.0, 3.0], tmp_path))
    want = load_run(path).history
    DAMAGE[kind](path)
    capfd.readouterr()
    again = Path(run_model(run, 3.0, [1.0, 2.0, 3.0], tmp_path))
    err = [ln for ln in capfd.readouterr().err.splitlines() if "damaged" in ln]
    assert again == path and len(err) == 1 and C.damage(path) is None
    assert load_run(path).history.equals(want)


def test_a_failed_build_leaves_the_good_entry_in_place(tmp_path):
    entry = tmp_path / "e"
    C.build(entry, lambda w: (w / "f.txt").write_text("good"))
    entry_bytes = (entry / "f.txt").read_bytes()

    def failing(w):
        (w / "f.txt").write_text("half")
        raise RuntimeError("the run failed")

    (entry / C.MANIFEST).write_text("{}")  # damaged: a rebuild is due
    with pytest.raises(RuntimeError):
        C.build(entry, failing)
    assert (entry / "f.txt").read_bytes() == entry_bytes  # not replaced by half a build
    assert not list(tmp_path.glob(C.BUILDING + "*"))


def test_unfinished_builds_of_dead_processes_are_removed(tmp_path):
    dead = tmp_path / "model" / f"{C.BUILDING}model-L6-abc-999999999"
    dead.mkdir(parents=True)
    (dead / "history.csv").write_text("half")
    C.remove_dead_builds(tmp_path)
    assert not dead.exists()
