"""The numbered examples run, print what they computed, and say what they claim: the printed
numbers are held to the run behind them and to a second computation of the same thing."""
import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest
from independent_geometry import gravity_oblique

from linmodel import Scene, simulate
from linmodel.graded import loop_on_grid

EX = Path(__file__).resolve().parent.parent / "examples"
NUM = r"([-+0-9.eE]+)"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EX / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_ex01_prints_the_onset_and_the_contact_a_stepped_loop_from_zero_breaks_first(capsys):
    L, dtheta = 20, 1e-3
    res = _load("ex01_onset").main(L=L, dtheta=dtheta)
    m = re.search(rf"onset theta exact {NUM}, stepped {NUM} \(dtheta = {NUM}\); first contact "
                  rf"\((\d+), (\d+)\) (xi|eta), depth (\d+)", capsys.readouterr().out)
    assert m, "ex01 printed no onset line"
    exact, stepped = float(m[1]), float(m[2])
    i, j, direction, depth = int(m[4]), int(m[5]), m[6], int(m[7])
    assert exact == pytest.approx(res.onset_theta_exact, abs=1e-6) and stepped == pytest.approx(res.onset_theta, abs=1e-4)
    assert res.onset_theta_exact < res.onset_theta <= res.onset_theta_exact + dtheta + 1e-12
    assert depth == L - 1 - i - j <= 1 and direction == "eta"  # Sec. 3: slip starts at the surface
    # the direct loop stepped from theta = 0 (no closed form) breaks that contact first. (At
    # L = 20 it shares the first step with its neighbour along the surface, (10, 8): their
    # closed-form onsets agree to 3e-14, so which of the two is named is round-off.)
    ref = simulate(Scene(L=L), theta_end=res.onset_theta, dtheta=dtheta, method="direct", skip_to_onset=False,
                   snapshots=[res.onset_theta])
    c = ref.ops.lat.contact_id(i, j, direction)
    first = np.flatnonzero(ref.state(res.onset_theta).slipped)
    assert ref.onset_theta == res.onset_theta and c in first
    assert np.all(ref.ops.lat.is_eta[first]) and np.all(ref.ops.lat.depth()[first] <= 1)
    # one paper step just below / above the exact onset breaks nothing / those contacts
    ops, Psi0, below = loop_on_grid(Scene(L=L), [res.onset_theta_exact - 1e-7])
    assert np.array_equal(below, Psi0)
    _, _, above = loop_on_grid(Scene(L=L), [res.onset_theta_exact + 1e-7])
    assert np.array_equal(np.flatnonzero(above != Psi0), first)


def test_ex02_slip_map_draws_the_eta_slips_where_the_lattice_puts_them(tmp_path, capsys):
    import matplotlib.pyplot as plt

    out = tmp_path / "map.png"
    res = _load("ex02_slip_map").main(str(out), L=30, theta=12.0)
    fig = plt.gcf()
    assert out.stat().st_size > 10_000
    lat = res.ops.lat
    s = res.state(12.0)
    dpsi = s.Psi - res.Psi0
    m = re.search(rf"(\d+) contacts slipped, total slip {NUM}", capsys.readouterr().out)
    assert int(m[1]) == int((dpsi != 0).sum()) and float(m[2]) == pytest.approx(np.abs(dpsi).sum(), abs=0.05)
    # the image: row j, column i, the eta contact's Psi - Psi0 at its lower site, NaN elsewhere
    img = np.ma.filled(fig.axes[0].images[0].get_array().astype(float), np.nan)
    assert img.shape == (30, 30)
    ci, cj = lat.contact_ij()
    e = lat.is_eta
    np.testing.assert_array_equal(img[cj[e], ci[e]], dpsi[e])
    assert np.isnan(img).sum() == 30 * 30 - e.sum()
    plt.close(fig)
    slipped = dpsi != 0
    assert slipped[e].sum() > 20 and not slipped[~e].any()  # zones of eta slip (Fig. 3(c))
    assert lat.depth()[slipped].min() <= 1  # they start at the free surface


def test_ex03_prints_the_reduced_onset_two_mu_g_eta_over_kt_and_beta_c(capsys):
    mup = 2.236
    rows = _load("ex03_reduced_model").main(L=30)
    out = capsys.readouterr().out
    _, g_eta = gravity_oblique(60.0, -15.0)
    printed = re.findall(rf"k_t = {NUM}: onset full {NUM}, reduced {NUM}, ratio {NUM}", out)
    assert len(printed) == len(rows) == 3
    for (kt, full, red), p in zip(rows, printed):
        mu = mup * np.sqrt(kt / 2)
        assert red == pytest.approx(2 * mu * g_eta / kt, rel=1e-12)  # Sec. 4, uniform shear
        assert float(p[0]) == kt and float(p[1]) == pytest.approx(full, abs=1e-4)
        assert float(p[2]) == pytest.approx(red, abs=1e-4) and float(p[3]) == pytest.approx(full / red, abs=1e-4)
    dev = [abs(full / red - 1) for _, full, red in rows]
    assert dev[0] > dev[1] > dev[2] and dev[2] < 0.02  # the full model approaches it as k_t -> 0
    beta = (np.sqrt(1 + mup**2) - 1) / mup
    m = re.search(rf"beta_c = {NUM} \(zones tilted atan\(beta_c\) = {NUM} deg", out)
    assert float(m[1]) == pytest.approx(beta, abs=1e-4)
    assert float(m[2]) == pytest.approx(np.degrees(np.arctan(beta)), abs=0.05)


def test_ex04_graded_loop_beats_uniform_steps_of_its_cost(capsys):
    result = _load("ex04_graded_loop").main(L=30)
    printed = re.findall(rf"(\d+) solves   slip field error at theta = 5: {NUM}", capsys.readouterr().out)
    assert [(int(a), float(b)) for a, b in printed] == [(n, float(f"{e:.2e}")) for _, n, e in result]
    rows = {name.split(" (")[0]: (solves, err) for name, solves, err in result}
    g, u16, u4 = rows["graded"], rows["uniform dtheta 0.016"], rows["uniform dtheta 0.004"]
    assert g[0] <= 1.2 * u16[0] and g[1] < u16[1] / 5  # same cost, several times more accurate
    assert g[1] < u4[1] and g[0] < u4[0] / 3  # more accurate than 4x finer uniform steps
    # uniform steps are first order: 4x finer is about 3x more accurate, not more
    assert 2 < u16[1] / u4[1] < 5


def test_ex05_reduced_solver_approaches_the_full_model():
    rows = _load("ex05_reduced_solver").main(L=20)
    (_, e1, of1, or1), (_, e2, of2, or2) = rows
    assert e2 < e1 / 2 and e2 < 0.15  # the reduced slip field is closer at the smaller k_t
    assert abs(of2 - or2) < abs(of1 - or1)  # and so is its onset
