"""The command line and the output folder: bad input, atomic snapshots, interruption."""
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from linmodel import Scene, SceneError, simulate

BAD = [
    (["--L", "1"], "L must be"),
    (["--L", "2.5"], "--L"),
    (["--mu", "nan"], "mu must be finite"),
    (["--mu", "-0.1"], "mu must be >= 0"),
    (["--kt", "0"], "kt must be in (0, "),
    (["--alpha0", "180"], "alpha0 must be in"),
    (["--alpha0", "inf"], "alpha0 must be finite"),
    (["--phig", "40"], "phig must satisfy"),
    (["--dtheta", "0"], "dtheta must be > 0"),
    (["--theta-end", "-1"], "theta_end must be >= 0"),
    (["--snapshots", "25"], "snapshots must lie in"),
    (["--walls", "glued"], "--walls: invalid choice"),
    (["--method", "magic"], "--method: invalid choice"),
    (["--method", "graded", "--grading", "0"], "grading must be > 0"),
    (["--method", "graded", "--dtheta", "1e-3", "--dtheta-min", "1e-2"], "dtheta_min must be in"),
    (["--threads", "0"], "threads must be an integer >= 1"),
    (["--kernel", "fortran"], "--kernel: invalid choice"),
    (["--frobnicate", "1"], "unrecognized arguments"),
]


@pytest.mark.parametrize("args,msg", BAD, ids=[b[0][0] + "=" + b[0][1] for b in BAD])
def test_bad_input_gets_one_line_exit_2_and_no_output(tmp_path, args, msg):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "linmodel", "run", "--L", "6", "--theta-end", "20", *args,
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and msg in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()


def test_python_api_rejects_bad_scene():
    with pytest.raises(SceneError, match=r"kt must be in \(0, "):
        Scene(kt=-1)
    with pytest.raises(SceneError, match="dtheta"):
        simulate(Scene(L=5), theta_end=1, dtheta=-1)


def test_cli_run_writes_summary_snapshots_and_history(tmp_path):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "linmodel", "run", "--L", "12", "--dtheta", "1e-3", "--theta-end", "5",
                        "--snapshots", "1,5", "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["onset_theta_exact"] < summary["onset_theta"] <= summary["onset_theta_exact"] + 1e-3 + 1e-12
    contacts = pd.read_csv(out / "theta_5.0000" / "contacts.csv")
    sites = pd.read_csv(out / "theta_5.0000" / "sites.csv")
    assert list(contacts.columns) == ["i", "j", "dir", "x", "y", "N", "T", "Psi", "Psi0", "slipped", "tension", "prescribed"]
    np.testing.assert_allclose(contacts["y"], (contacts["j"] + 0.5 * (contacts["dir"] == "eta")) * np.sqrt(3) / 2)
    assert {"i", "j", "x", "y", "U", "V", "Phi", "sigma_xx", "sigma_xy", "sigma_yx", "sigma_yy", "phi_c"} <= set(sites.columns)
    assert len(contacts) == 12 * 11 and len(sites) == 12 * 13 // 2
    z = np.load(out / "theta_5.0000" / "state.npz")
    np.testing.assert_allclose(z["Psi"], contacts["Psi"].to_numpy(), rtol=1e-15)
    hist = pd.read_csv(out / "history.csv")
    assert hist["theta"].iloc[0] == 0 and hist["theta"].iloc[-1] == pytest.approx(5)


def test_interrupted_run_keeps_finished_snapshots(tmp_path, monkeypatch):
    import importlib

    simmod = importlib.import_module("linmodel.simulate")

    real = simmod._write_snapshot
    calls = []

    def write_then_die(*args):
        real(*args)
        calls.append(args[2].theta)
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(simmod, "_write_snapshot", write_then_die)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        simulate(Scene(L=12), theta_end=6, dtheta=1e-3, snapshots=[1, 4, 6], out=out)
    done = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert done == ["theta_1.0000", "theta_4.0000"]
    assert not list(out.rglob(".kitsunezaki-part-*"))
    for d in done:
        assert len(pd.read_csv(out / d / "contacts.csv")) == 12 * 11
    assert not (out / "summary.json").exists()
    listed = {ln.split('file="')[1].split("/")[0] for ln in (out / "run.pvd").read_text().splitlines() if 'file="' in ln}
    assert listed and listed <= set(done)  # the series never names a snapshot that is not on disk


def test_repeated_run_gives_the_same_bits():
    a = simulate(Scene(L=20), theta_end=6, dtheta=1e-3, snapshots=[6])
    b = simulate(Scene(L=20), theta_end=6, dtheta=1e-3, snapshots=[6])
    assert np.array_equal(a.state(6).Psi, b.state(6).Psi)


def test_a_run_loaded_from_its_folder_is_the_run(tmp_path):
    from linmodel import load_run

    r = simulate(Scene(L=10), theta_end=4, dtheta=1e-3, snapshots=[2, 4], out=tmp_path / "run")
    back = load_run(tmp_path / "run")
    assert back.scene == r.scene and back.onset_theta == r.onset_theta and sorted(back.snapshots) == [2.0, 4.0]
    for th in (2.0, 4.0):
        a, b = r.state(th), back.state(th)
        for name in ("q", "N", "T", "Psi", "slipped", "Psi_eq"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(back.Psi0, r.Psi0)
    pd.testing.assert_frame_equal(back.history, r.history, check_dtype=False)


def test_a_snapshot_at_an_off_grid_theta_end_is_found():
    """theta_end = 1.0008 with dtheta = 1e-3 ends on the step at 1.0: the snapshot asked for at
    1.0008 is that last state, and asking for it by its own angle finds it."""
    r = simulate(Scene(L=6), theta_end=1.0008, dtheta=1e-3, snapshots=[1.0008])
    assert r.state(1.0008).theta == pytest.approx(1.0) and r.summary["theta_end"] == pytest.approx(1.0)
    with pytest.raises(KeyError):
        r.state(1.0025)
