"""The runs behind each side's uncertainty (comparisons.variants): the model's variants differ
from the compared sides only where a physically equivalent change should move them, run the same
serial or as Dask tasks, and are cached."""
import numpy as np

from comparisons import variants as V
from comparisons.sweep import local_client
from linmodel import Scene


def test_the_model_variants_are_the_compared_sides_and_their_equivalent_runs():
    runs = V.model_runs(Scene(L=10), 100.0, 1e-3, perturbed=2)
    labels = [r.label for r in runs]
    assert [r.compared for r in runs] == [True, True, False, False, False, False]
    assert labels[:2] == ["model, rigid walls", "model, k_w = 100"]
    assert runs[2].scene.kw == V.STIFFER_WALLS * 100.0 and runs[3].dtheta == 5e-4
    assert {r.seed for r in runs[4:]} == {1, 2} and all(r.direction_perturbation == V.DIRECTION_PERTURBATION
                                                         for r in runs[4:])
    fixed = V.model_runs(Scene(L=10, walls="fixed"), 100.0, 1e-3)
    assert [r.label for r in fixed][:1] == ["model, rigid walls"] and not any(r.scene.kw for r in fixed)
    assert len(V.model_runs(Scene(L=10), 100.0, 1e-3, variants=False)) == 2


def test_model_runs_as_dask_tasks_equal_the_serial_runs_and_are_reused(tmp_path, capfd):
    runs = V.model_runs(Scene(L=8, mu=0.3), 100.0, 2e-3, perturbed=1)
    snaps = [1.0, 2.0, 3.0]
    serial = V.model_sides(runs, 3.0, snaps, tmp_path / "a")
    client = local_client(2)
    try:
        parallel = V.model_sides(runs, 3.0, snaps, tmp_path / "b", client=client)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    for s, p in zip(serial, parallel):
        assert s.name == p.name and s.history.equals(p.history)
        assert np.array_equal(s.at(3.0)["dPsi"], p.at(3.0)["dPsi"])
    # the turned contacts move the late state a little, and only a little
    d = np.abs(serial[-1].at(3.0)["dPsi"] - serial[0].at(3.0)["dPsi"]).max()
    assert 0 < d < 1e-3 * np.abs(serial[0].at(3.0)["dPsi"]).max()
    entries = sorted((tmp_path / "a" / "model").iterdir())
    capfd.readouterr()
    again = V.model_sides(runs, 3.0, snaps, tmp_path / "a")
    assert sorted((tmp_path / "a" / "model").iterdir()) == entries
    assert all(a.history.equals(b.history) for a, b in zip(again, serial))
