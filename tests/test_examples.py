"""The numbered examples run, and say what they claim."""
import importlib.util
from pathlib import Path

EX = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EX / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_ex01_onset_stepped_within_one_step_of_exact():
    res = _load("ex01_onset").main(L=20, dtheta=1e-3)
    assert res.onset_theta_exact < res.onset_theta <= res.onset_theta_exact + 1e-3 + 1e-12


def test_ex02_slip_map_shows_zones_from_the_surface(tmp_path):
    out = tmp_path / "map.png"
    res = _load("ex02_slip_map").main(str(out), L=30, theta=12.0)
    assert out.stat().st_size > 10_000
    lat = res.ops.lat
    s = res.state(12.0)
    slipped = (s.Psi - res.Psi0) != 0
    assert slipped[lat.is_eta].sum() > 20 and not slipped[~lat.is_eta].any()
    assert lat.depth()[slipped].min() <= 1  # they start at the free surface


def test_ex03_reduced_model_limit():
    rows = _load("ex03_reduced_model").main(L=30)
    dev = [abs(full / red - 1) for _, full, red in rows]
    assert dev[0] > dev[1] > dev[2] and dev[2] < 0.02


def test_ex04_graded_loop_beats_uniform_steps_of_its_cost():
    rows = {name.split(" (")[0]: (solves, err) for name, solves, err in _load("ex04_graded_loop").main(L=30)}
    g, u16, u4 = rows["graded"], rows["uniform dtheta 0.016"], rows["uniform dtheta 0.004"]
    assert g[0] <= 1.2 * u16[0] and g[1] < u16[1] / 5  # same cost, several times more accurate
    assert g[1] < u4[1] and g[0] < u4[0] / 3  # more accurate than 4x finer uniform steps


def test_ex05_reduced_solver_approaches_the_full_model():
    rows = _load("ex05_reduced_solver").main(L=20)
    (_, e1, of1, or1), (_, e2, of2, or2) = rows
    assert e2 < e1 / 2 and e2 < 0.15  # the reduced slip field is closer at the smaller k_t
    assert abs(of2 - or2) < abs(of1 - or1)  # and so is its onset
