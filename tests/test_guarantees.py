"""What the project promises (README, "Guarantees"), tried the way a careless user would: output
folders never lose a user's file or mix two runs, interrupted and killed runs leave only
complete snapshots, bad input is one line and exit status 2 before any work, the API checks
its arguments as the CLI does, and edge cases are reported as what they are."""
from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dem_reference
from linmodel import Scene, SceneError, simulate

PY = [sys.executable, "-m"]


def cli(*args, timeout=300, env=None, preexec_fn=None):
    return subprocess.run([*PY, *args], capture_output=True, text=True, timeout=timeout,
                          env=None if env is None else dict(os.environ, **env), preexec_fn=preexec_fn)


def one_line_error(p, *needles):
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def snapshot_folders(out: Path):
    return sorted(p.name for p in out.iterdir() if p.is_dir() and p.name.startswith("theta_"))


def assert_complete_snapshots(out: Path):
    for d in snapshot_folders(out):
        assert {f.name for f in (out / d).iterdir()} == {"contacts.csv", "sites.csv", "state.npz", "particles.vtu",
                                                       "walls.vtu"}, d


# --- output folders ---------------------------------------------------------------------------
RUN = ["linmodel", "run", "--L", "8", "--dtheta", "1e-3", "--quiet"]


def test_run_refuses_a_folder_with_a_users_file_and_keeps_it(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    p = cli(*RUN, "--theta-end", "1", "--out", str(tmp_path))
    one_line_error(p, "notes.txt")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["notes.txt"]


def test_overwrite_writes_beside_a_users_file_and_never_deletes_it(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    assert cli(*RUN, "--theta-end", "1", "--out", str(tmp_path), "--overwrite").returncode == 0
    assert (tmp_path / "notes.txt").read_text() == "mine" and (tmp_path / "summary.json").exists()
    assert cli(*RUN, "--theta-end", "2", "--out", str(tmp_path), "--overwrite").returncode == 0
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert snapshot_folders(tmp_path) == ["theta_2.0000"]


def test_rerun_replaces_the_earlier_run_and_the_summary_names_what_is_on_disk(tmp_path):
    out = tmp_path / "run"
    assert cli(*RUN, "--theta-end", "3", "--snapshots", "1,2", "--out", str(out)).returncode == 0
    assert snapshot_folders(out) == ["theta_1.0000", "theta_2.0000", "theta_3.0000"]
    assert cli(*RUN, "--theta-end", "2.5", "--snapshots", "0.5", "--out", str(out)).returncode == 0
    assert snapshot_folders(out) == ["theta_0.5000", "theta_2.5000"]
    summary = json.loads((out / "summary.json").read_text())
    assert [f"theta_{t:.4f}" for t in summary["snapshots"]] == snapshot_folders(out)


@pytest.mark.parametrize("where", ["file", "unwritable"])
def test_bad_output_place_is_found_before_any_work(tmp_path, where):
    if where == "file":
        target = tmp_path / "afile"
        target.write_text("x")
    else:
        target = Path("/proc/kitsunezaki-out")  # nobody may create folders in /proc
    t = time.time()
    p = cli(*RUN[:-1], "--L", "60", "--theta-end", "20", "--dtheta", "1e-4", "--out", str(target))
    one_line_error(p, "out")
    assert time.time() - t < 20  # refused up front, not after an L = 60 run
    if where == "file":
        assert target.read_text() == "x"


def test_two_runs_into_one_folder_the_second_is_refused(tmp_path):
    out = tmp_path / "run"
    # long enough to outlast the second one with the compiled kernel (L = 40 at 1e-4 takes 2 s)
    first = subprocess.Popen([*PY, *RUN[:-1], "--L", "40", "--theta-end", "20", "--dtheta", "5e-6", "--quiet",
                              "--out", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(200):  # until the first run holds the folder
            if (out / ".kitsunezaki-output.lock").exists():
                break
            time.sleep(0.05)
        time.sleep(0.5)
        second = cli(*RUN, "--theta-end", "1", "--out", str(out))
        assert first.poll() is None, "the first run ended before the second tried the folder: no test"
        one_line_error(second, "in use")
    finally:
        first.kill()
        first.communicate()  # waits and closes the pipe


def _default_sigint():
    # a shell starts background jobs with SIGINT ignored, and Python then installs no
    # KeyboardInterrupt handler: the run under test gets the default a terminal gives it
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_and_signal(out, sig, after_snapshots=12, L=24):
    # past the onset (the 9 snapshots before it are closed forms, written at once), in a run long
    # enough to be signalled in its loop however fast the machine (the kernel does 1e-4 in seconds)
    proc = subprocess.Popen([*PY, "linmodel", "run", "--L", str(L), "--dtheta", "2e-5", "--theta-end", "20",
                             "--snapshots", ",".join(str(t) for t in np.arange(0.25, 20, 0.25)), "--quiet",
                             "--out", str(out)], stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    try:
        for _ in range(4800):
            if out.exists() and len(snapshot_folders(out)) >= after_snapshots:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it was signalled: no test"
        proc.send_signal(sig)
        proc.stderr_text = proc.communicate(timeout=60)[1]  # waits and closes the pipe
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc


def test_sigint_leaves_only_complete_snapshots_and_no_summary(tmp_path):
    out = tmp_path / "run"
    proc = _start_and_signal(out, signal.SIGINT)
    lines = [ln for ln in proc.stderr_text.splitlines() if ln.strip()]
    assert proc.returncode == 130 and len(lines) == 1 and "interrupted" in lines[0], proc.stderr_text
    assert len(snapshot_folders(out)) >= 2
    assert_complete_snapshots(out)
    assert not list(out.rglob(".kitsunezaki-part-*")) and not list(out.glob(".kitsunezaki-tmp-*"))
    assert not (out / "summary.json").exists()  # the run did not finish: nothing claims it did


def test_sigkill_leftovers_are_cleaned_by_the_next_run(tmp_path):
    out = tmp_path / "run"
    _start_and_signal(out, signal.SIGKILL, after_snapshots=3)
    assert_complete_snapshots(out)
    (out / ".kitsunezaki-tmp-theta_9.0000").mkdir()  # what a kill during a snapshot's write leaves
    (out / ".kitsunezaki-part-history.csv-abc").write_text("half")
    assert cli(*RUN, "--theta-end", "1", "--out", str(out)).returncode == 0
    assert not list(out.rglob(".kitsunezaki-part-*")) and not list(out.glob(".kitsunezaki-tmp-*"))
    assert snapshot_folders(out) == ["theta_1.0000"]


def test_close_graded_snapshots_get_folders_of_their_own(tmp_path):
    out = tmp_path / "run"
    simulate(Scene(L=8), theta_end=3, dtheta=0.1, method="graded", snapshots=[2.5, 2.50004], dtheta_min=1e-5,
             out=out)
    names = snapshot_folders(out)
    assert names == ["theta_2.5000", "theta_2.50004"]


# --- bad input: one line, exit 2, nothing written, before any work ------------------------------
@pytest.mark.parametrize("args,needle", [
    (["--kt", "1e308"], "kt must be in"),
    (["--kw", "1e300"], "kw must be in"),
    (["--L", "99999999999"], "GB"),
    (["--dtheta", "1e308", "--theta-end", "2"], "dtheta must be <= theta_end"),
])
def test_linmodel_bad_values_are_one_line(tmp_path, args, needle):
    out = tmp_path / "run"
    one_line_error(cli(*RUN, "--theta-end", "2", *args, "--out", str(out)), needle)
    assert not out.exists()


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


def test_a_scene_too_large_for_the_memory_limit_is_refused_with_an_estimate(tmp_path):
    out = tmp_path / "run"
    line = one_line_error(cli(*RUN, "--L", "2000", "--theta-end", "1", "--out", str(out), preexec_fn=_limit_memory),
                          "L = 2000 needs about", "GB", "force")
    assert not out.exists(), line


def test_figures_with_a_bad_L_write_nothing(tmp_path):
    out = tmp_path / "figs"
    one_line_error(cli("linmodel", "figures", "--L", "1", "--out", str(out)), "L must be")
    assert not out.exists()


@pytest.mark.parametrize("args,needle", [
    (["--snapshots", "nan"], "snapshots"),
    (["--theta-end", "-1"], "theta_end"),
    (["--rate", "0"], "rate"),
    (["--engine", "nosuch"], "--engine"),
    (["--np", "2"], "np"),  # YADE has no MPI option
    (["--theta-end", "1e300"], "--theta-end"),  # the cost estimate: refused before any engine starts
    (["--time-limit", "-5"], "--time-limit"),
    (["--checkpoint-minutes", "nan"], "--checkpoint-minutes"),
])
def test_dem_reference_bad_values_are_one_line_exit_2(tmp_path, args, needle):
    out = tmp_path / "out"
    one_line_error(cli("dem_reference", "run", "--L", "6", "--theta-end", "1", *args, "--cache", str(tmp_path / "c"),
                       "--out", str(out)), needle)
    assert not out.exists() and not (tmp_path / "c").exists()


def test_wall_time_limit_is_an_alias_of_time_limit(tmp_path):
    p = cli("dem_reference", "run", "--L", "6", "--theta-end", "1", "--wall-time-limit", "7", "--dry-run")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["limits"]["time_limit"] == 7.0


def test_comparisons_bad_limits_are_one_line(tmp_path):
    out = tmp_path / "cmp"
    one_line_error(cli("comparisons", "run", "--L", "6", "--stall-minutes", "-1", "--out", str(out)), "--stall-minutes")
    assert not out.exists()


@pytest.mark.parametrize("factor", ["-1", "nan", "0", "inf"])
def test_comparisons_bad_rate_factor_is_one_line(tmp_path, factor):
    out = tmp_path / "cmp"
    one_line_error(cli("comparisons", "run", "--L", "6", "--rate-factor", factor, "--out", str(out)), "rate_factor")
    assert not out.exists()


@pytest.mark.parametrize("args,needle", [
    (["--yade-damping", "1.5"], "damping (local damping) must be in [0, 1)"),
    (["--yade-damping-elastic", "nan"], "damping_elastic (local damping) must be in [0, 1)"),
    (["--engine", "liggghts", "--yade-damping", "0.2"], "damping: an option of YADE, which is not among the engines"),
])
def test_comparisons_bad_engine_options_are_one_line(tmp_path, args, needle):
    out = tmp_path / "cmp"
    one_line_error(cli("comparisons", "run", "--L", "6", *args, "--out", str(out)), needle)
    assert not out.exists()


def test_a_missing_engine_is_reported_before_any_model_run(tmp_path):
    out = tmp_path / "cmp"
    t = time.time()
    p = cli("comparisons", "run", "--L", "30", "--engine", "liggghts", "--out", str(out),
            env={"DEM_LIGGGHTS": "/nonexistent/liggghts"})
    one_line_error(p, "LIGGGHTS is not installed", "apt-get")
    assert time.time() - t < 20 and not out.exists()


@pytest.mark.dem
@pytest.mark.skipif(not dem_reference.ENGINES["yade"].available(), reason="YADE not installed (apt-get install -y yade)")
def test_dem_run_out_never_deletes_what_is_there(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    one_line_error(cli("dem_reference", "run", "--L", "6", "--theta-end", "0", "--out", str(out)), "notes.txt")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    one_line_error(cli("dem_reference", "run", "--L", "6", "--theta-end", "0", "--cache", str(out / "cache"),
                       "--out", str(out), "--overwrite"), "must not contain")
    p = cli("dem_reference", "run", "--L", "6", "--theta-end", "0", "--cache", str(tmp_path / "c"), "--out", str(out),
            "--overwrite")
    assert p.returncode == 0, p.stderr
    assert (out / "notes.txt").read_text() == "mine" and (out / "meta.json").exists()
    assert dem_reference.load(out).meta["status"] == "done"


# --- the API checks what the CLI checks --------------------------------------------------------
def test_api_takes_numpy_scalars():
    sc = Scene(L=np.int64(5), mu=np.float32(0.5), kt=np.float64(0.1))
    assert sc.L == 5 and isinstance(sc.L, int)
    r = simulate(sc, theta_end=np.float64(3.0), dtheta=np.float64(0.01), snapshots=np.array([1.0, 3.0]))
    assert sorted(r.snapshots) == [1.0, 3.0]


@pytest.mark.parametrize("kw,needle", [
    (dict(snapshots="10"), "snapshots must be a list"),
    (dict(theta_end="2"), "theta_end must be a number"),
    (dict(dtheta=True), "dtheta must be a number"),
    (dict(history_dtheta=0), "history_dtheta must be > 0"),
    (dict(history_dtheta=float("nan")), "history_dtheta must be finite"),
    (dict(psi0_perturbation=-1), "psi0_perturbation"),
    (dict(seed=1.5), "seed"),
    (dict(snapshots=[float("nan")]), "snapshots must be finite"),
])
def test_api_rejects_what_the_cli_rejects_naming_the_parameter(kw, needle):
    args = dict(theta_end=2.0, dtheta=0.01)
    args.update(kw)
    with pytest.raises(SceneError, match=needle):
        simulate(Scene(L=5), **args)


def test_scene_rejects_strings_and_bools():
    for bad in (dict(L="5"), dict(L=True), dict(mu="0.5"), dict(L=5.5)):
        with pytest.raises(SceneError):
            Scene(**bad)


# --- honest edge cases -------------------------------------------------------------------------
def test_a_scene_that_never_slips_says_so():
    r = simulate(Scene(L=2), theta_end=5, dtheta=0.01)
    assert r.summary["onset_theta_exact"] is None and r.onset_theta is None
    assert any("ever slips" in w for w in r.summary["warnings"])


def test_a_scene_starting_in_tension_warns(tmp_path):
    r = simulate(Scene(L=20, alpha0=169, phig=10), theta_end=0.5, dtheta=0.01)
    assert any("in tension at theta = 0" in w for w in r.summary["warnings"])
    p = cli("linmodel", "run", "--L", "20", "--alpha0", "169", "--phig", "10", "--theta-end", "0.5", "--dtheta", "0.01",
            "--quiet", "--out", str(tmp_path / "run"))
    assert p.returncode == 0 and "warning:" in p.stderr and "in tension at theta = 0" in p.stderr
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["warnings"] == r.summary["warnings"]


@pytest.fixture
def python_ctrl_c():
    """SIGINT as an interactive Python has it: a shell that starts a command in the background
    hands it SIGINT ignored, and then no Ctrl-C reaches it at all (nothing to test)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_a_ctrl_c_while_a_snapshot_folder_is_written_waits_until_it_is_in_place(tmp_path, python_ctrl_c):
    """The interrupt that make test once caught between a snapshot's writing and its rename (its
    temporary folder left behind), made deterministic: SIGINT arrives inside the folder's block;
    the block runs to its end, the folder is in place whole, and KeyboardInterrupt comes after."""
    from linmodel.outdir import TMP_PREFIX, OutputFolder

    done = []
    with OutputFolder(tmp_path / "out", "test") as o:
        with pytest.raises(KeyboardInterrupt):
            with o.folder("theta_1.0000") as d:
                (d / "a.csv").write_text("a")
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)  # the signal is delivered here, and held
                (d / "b.csv").write_text("b")
                done.append(True)
    assert done == [True]
    assert sorted(p.name for p in (tmp_path / "out" / "theta_1.0000").iterdir()) == ["a.csv", "b.csv"]
    assert not list((tmp_path / "out").glob(TMP_PREFIX + "*"))
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


def test_a_second_ctrl_c_while_a_snapshot_folder_is_written_stops_at_once_and_leaves_no_part(tmp_path, python_ctrl_c):
    from linmodel.outdir import TMP_PREFIX, OutputFolder

    with OutputFolder(tmp_path / "out", "test") as o:
        with pytest.raises(KeyboardInterrupt):
            with o.folder("theta_1.0000") as d:
                (d / "a.csv").write_text("a")
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)  # the second is raised here
                pytest.fail("the second Ctrl-C did not stop the block")
    assert not (tmp_path / "out" / "theta_1.0000").exists()
    assert not list((tmp_path / "out").glob(TMP_PREFIX + "*"))
