"""A user's file is never touched: the reproductions of issue 25, each as a test. The project
deletes or replaces only what its folder record proves it wrote (name and content hash); a run
that would have to replace anything else refuses before any work, naming it."""
import json
import subprocess
import sys

import pytest

from linmodel import Scene, simulate
from linmodel.outdir import MARKER, OutputError, OutputFolder

PY = [sys.executable, "-m"]


def cli(*args):
    return subprocess.run([*PY, *args], capture_output=True, text=True, timeout=300)


def one_line(p, *needles):
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def snapshot(folder):
    """Every file below ``folder`` with its bytes (what "untouched" is checked against)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


USER_LEFTOVER_LOOKALIKES = {"download.part": b"half a download", ".tmp-draft": b"my draft",
                            ".tmp-photos/img.jpg": b"\xff\xd8 a photo"}


def _put(folder, files):
    for name, data in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)


def test_files_named_like_leftovers_are_the_users_and_survive_a_run(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    _put(out, USER_LEFTOVER_LOOKALIKES)
    one_line(cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--out", str(out)), "did not write")
    assert snapshot(out) == USER_LEFTOVER_LOOKALIKES
    p = cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--out", str(out), "--overwrite")
    assert p.returncode == 0, p.stderr
    assert {k: v for k, v in snapshot(out).items() if k in USER_LEFTOVER_LOOKALIKES} == USER_LEFTOVER_LOOKALIKES


@pytest.mark.parametrize("name", ["summary.json", "history.csv", "theta_1.0000/mynotes.txt"])
def test_overwrite_refuses_where_a_users_file_stands_in_the_way_and_names_it(tmp_path, name):
    out = tmp_path / "run"
    out.mkdir()
    _put(out, {name: b"the user's own"})
    before = snapshot(out)
    line = one_line(cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--snapshots", "1", "--out", str(out),
                        "--overwrite"), name)
    assert "nothing was changed" in line
    assert snapshot(out) == before


def test_a_file_of_the_projects_that_the_user_edited_is_the_users(tmp_path):
    out = tmp_path / "run"
    simulate(Scene(L=6), theta_end=1, dtheta=0.01, snapshots=[1], out=out)
    (out / "summary.json").write_text('{"my": "edit"}')
    one_line(cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--dtheta", "0.01", "--out", str(out)),
             "summary.json")
    assert (out / "summary.json").read_text() == '{"my": "edit"}'


def test_a_rerun_replaces_exactly_its_own_files(tmp_path):
    out = tmp_path / "run"
    simulate(Scene(L=6), theta_end=1, dtheta=0.01, snapshots=[0.5, 1], out=out)
    simulate(Scene(L=6), theta_end=1, dtheta=0.01, snapshots=[1], out=out)
    assert not (out / "theta_0.5000").exists() and (out / "theta_1.0000" / "state.npz").exists()
    assert json.loads((out / "summary.json").read_text())["snapshots"] == [1.0]


def test_an_edited_record_never_makes_a_run_delete_outside_the_folder(tmp_path):
    out = tmp_path / "run"
    simulate(Scene(L=6), theta_end=1, dtheta=0.01, out=out)
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me")
    rec = json.loads((out / MARKER).read_text())
    for bad in ("../precious.txt", str(victim), "a/../../precious.txt"):
        rec["files"] = {bad: ["0" * 64]}
        (out / MARKER).write_text(json.dumps(rec))
        one_line(cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--out", str(out), "--overwrite"),
                 "damaged or was edited")
        assert victim.read_text() == "keep me"
    with pytest.raises(OutputError, match="damaged or was edited"):
        OutputFolder(out, "linmodel run", overwrite=True)


def test_a_record_naming_a_link_to_outside_deletes_nothing_there(tmp_path):
    out = tmp_path / "run"
    simulate(Scene(L=6), theta_end=1, dtheta=0.01, out=out)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "f.txt").write_text("mine")
    (out / "link").symlink_to(outside)
    rec = json.loads((out / MARKER).read_text())
    rec["files"]["link/f.txt"] = ["0" * 64]
    (out / MARKER).write_text(json.dumps(rec))
    one_line(cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--out", str(out), "--overwrite"), "outside")
    assert (outside / "f.txt").read_text() == "mine"


def test_input_writers_and_the_paraview_series_refuse_to_replace_a_users_file(tmp_path):
    for cmd, name in (("write-script", "scene.py"), ("write-deck", "in.deck")):
        d = tmp_path / cmd
        d.mkdir()
        (d / name).write_text("# my own")
        one_line(cli("dem_reference", cmd, "--L", "6", "--theta-end", "1", "--out", str(d), "--overwrite"), name)
        assert snapshot(d) == {name: b"# my own"}
    run = tmp_path / "model"
    run.mkdir()
    (run / "run.pvd").write_text("my series")
    one_line(cli("linmodel", "run", "--L", "6", "--theta-end", "1", "--out", str(run), "--overwrite"), "run.pvd")
    assert snapshot(run) == {"run.pvd": b"my series"}
