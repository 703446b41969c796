"""A third engine is one folder and one registry line: registered here as a stand-in, its options
appear in every CLI's --help and reach a dry run, with no CLI or report naming it."""
import dataclasses
import json

import pytest

import dem_reference
from comparisons.__main__ import main as compare_main
from dem_reference.__main__ import main as dem_main
from dem_reference.engine import Engine
from dem_reference.options import EngineOptions, between, option


@dataclasses.dataclass(frozen=True)
class DummyOptions(EngineOptions):
    stiffness_boost: float = option(1.0, "a knob only this engine has", between(0.0, 10.0, "(times)"))


class DummyEngine(Engine):
    Options, name, title = DummyOptions, "dummy", "Dummy"
    packages, write_command = ("dummy-dem",), "write-dummy"

    def available(self):
        return True

    def inputs(self, scene, protocol, options):
        return {"dummy.in": f"L {scene.L} boost {options.stiffness_boost}\n"}

    def command(self, work, options):
        return ["true"]


@pytest.fixture
def dummy(monkeypatch):
    monkeypatch.setitem(dem_reference.ENGINES, "dummy", DummyEngine())


def _help(main, argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    return capsys.readouterr().out


def test_a_registered_engine_gets_its_option_flags_in_every_cli_help(dummy, capsys):
    for main, argv in ((compare_main, ["run", "--help"]), (dem_main, ["run", "--help"]),
                       (dem_main, ["write-dummy", "--help"])):
        out = _help(main, argv, capsys)
        assert "--dummy-stiffness-boost" in out and "a knob only this engine has" in out, argv
        assert "--dummy-vtk-every" in out  # the options every engine has
    assert "--dummy-stiffness-boost" not in _help(dem_main, ["write-script", "--help"], capsys)


def test_a_registered_engine_runs_a_dry_run_with_its_options(dummy, capsys, tmp_path):
    assert compare_main(["run", "--engine", "dummy", "--dummy-stiffness-boost", "2.5", "--L", "6", "--dry-run",
                         "--out", str(tmp_path / "cmp")]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["engines"] == ["dummy"] and plan["options"]["dummy"]["stiffness_boost"] == 2.5
    assert dem_main(["run", "--engine", "dummy", "--engine-option", "dummy.stiffness_boost=3", "--L", "6",
                     "--theta-end", "1", "--dry-run"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["engine"] == "dummy" and plan["options"]["stiffness_boost"] == 3.0 and plan["inputs"] == ["dummy.in"]
    assert not (tmp_path / "cmp").exists()  # a dry run writes nothing


def test_a_registered_engines_bad_option_is_one_line_naming_it(dummy, capsys, tmp_path):
    assert compare_main(["run", "--engine", "dummy", "--dummy-stiffness-boost", "11", "--L", "6", "--dry-run",
                         "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stiffness_boost must be in [0, 10]" in err[0]
    assert compare_main(["run", "--dummy-stiffness-boost", "2", "--L", "6", "--dry-run", "--out",
                         str(tmp_path / "cmp")]) == 2
    assert "an option of Dummy, which is not among the engines" in capsys.readouterr().err
