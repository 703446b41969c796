"""The error contract, table-driven: every subcommand of every CLI, each option with values out of
its range, answers with one line on stderr naming the option, exit status 2, and nothing
written. Run in-process (the CLIs' ``main``), so the few hundred cases take seconds; a case that
is accidentally valid does no harm (dry runs, tiny scenes) and fails its row."""
import pytest

from comparisons.__main__ import main as compare_main
from dem_reference.__main__ import main as dem_main
from linmodel.cli import main as model_main

# (option, bad value, text the one line must contain)
SCENE = [("--L", v, "L") for v in ("1", "0", "-5", "2.5", "abc", "nan", "99999")] + \
        [("--mu", v, "mu") for v in ("-0.1", "nan", "inf", "abc")] + \
        [("--kt", v, "kt") for v in ("0", "-1", "1e308", "nan", "abc")] + \
        [("--alpha0", v, "alpha0") for v in ("10", "170", "nan", "-60", "abc")] + \
        [("--phig", v, "phig") for v in ("30", "-45", "nan", "abc")] + \
        [("--walls", "rough", "walls"), ("--rotating", "zeta", "rotating")] + \
        [("--kw", v, "kw") for v in ("0", "-1", "1e300", "nan", "abc")]
RUN = [("--dtheta", v, "dtheta") for v in ("0", "-1", "nan", "abc")] + \
      [("--theta-end", v, "theta") for v in ("-1", "nan", "abc")]
MODEL = RUN + [("--snapshots", v, "snapshots") for v in ("abc", "nan", "30", "-1")] + \
        [("--method", "x", "method"), ("--solver", "x", "solver"), ("--dtheta", "1e308", "dtheta")]
REDUCED = RUN + [("--refine", v, "refine") for v in ("2", "0", "-1", "1000001", "abc")] + \
          [("--form", "x", "form"), ("--N0", "x", "N0"), ("--snapshots", "nan", "snapshots")]
FIGURES = [("--L", v, "L") for v in ("1", "abc")] + [("--dtheta", v, "dtheta") for v in ("0", "nan")] + \
          [("--theta", v, "theta") for v in ("-1", "nan")]
PROTOCOL = [("--theta-end", v, "theta_end") for v in ("-1", "nan", "abc")] + \
           [("--snapshots", v, "snapshots") for v in ("nan", "25", "abc")] + \
           [("--rate", v, "rate") for v in ("0", "-1", "nan")] + [("--rate-elastic", "0", "rate_elastic")] + \
           [("--history-dtheta", v, "history_dtheta") for v in ("0", "-1")]
ENGINE_OPTIONS = [("--yade-damping", v, "damping") for v in ("1.5", "-0.1", "nan")] + \
                 [("--yade-damping-elastic", "1", "damping_elastic"), ("--liggghts-zeta", "1", "zeta"),
                  ("--liggghts-np", "0", "np"), ("--liggghts-dither", "5", "dither"),
                  ("--native-vtk-every", "-1", "vtk_every"), ("--yade-vtk-every", "abc", "vtk-every"),
                  ("--engine-option", "bad", "--engine-option"), ("--engine-option", "yade.nosuch=1", "nosuch"),
                  ("--engine-option", "yade.damping=abc", "damping"), ("--engine-option", "nosuch.x=1", "ENGINE")]
COMPARE = [("--engine", v, "--engine") for v in ("nosuch", ",")] + \
          [("--theta-end", v, "theta_end") for v in ("0.5", "1e5", "nan")] + \
          [("--dtheta", v, "dtheta") for v in ("0", "-1")] + \
          [("--rate-factor", v, "rate_factor") for v in ("0", "101", "nan")] + \
          [("--ensemble", v, "perturbed") for v in ("-1", "51", "abc")]

CASES = []
for cmd, base, table in [
        ((model_main, "run"), ["--L", "6", "--theta-end", "1"], SCENE + MODEL),
        ((model_main, "reduced"), ["--L", "6", "--theta-end", "1"], SCENE + REDUCED),
        ((model_main, "figures"), [], FIGURES),
        ((dem_main, "run"), ["--L", "6", "--theta-end", "1", "--dry-run"], SCENE + PROTOCOL + ENGINE_OPTIONS),
        ((dem_main, "write-script"), ["--L", "6", "--theta-end", "1"], SCENE + PROTOCOL),
        ((dem_main, "write-deck"), ["--L", "6", "--theta-end", "1"], SCENE + PROTOCOL),
        ((compare_main, "run"), ["--L", "6", "--dry-run"], SCENE + COMPARE + ENGINE_OPTIONS)]:
    for opt, value, needle in table:
        CASES.append(pytest.param(cmd, [*base, opt, value], needle, id=f"{cmd[1]} {opt} {value}"))
# the same option twice: argparse keeps the last one, so put the bad value last
CASES += [pytest.param((dem_main, "install"), ["--engine", "nosuch"], "--engine", id="install nosuch"),
          pytest.param((compare_main, "sweep"), ["/nonexistent/table.csv"], "table", id="sweep missing table"),
          pytest.param((compare_main, "sweep"), ["TABLE", "--workers", "0"], "workers", id="sweep workers 0"),
          pytest.param((compare_main, "sweep"), ["TABLE", "--scheduler", "nonsense"], "--scheduler",
                       id="sweep scheduler nonsense"),
          pytest.param((compare_main, "sweep"), ["LATIN1"], "UTF-8", id="sweep non-utf8 table"),
          pytest.param((compare_main, "sweep"), ["BADCOLUMN"], "unknown columns", id="sweep unknown column"),
          pytest.param((compare_main, "sweep"), ["ALLBAD"], "no row", id="sweep every row invalid"),
          pytest.param((compare_main, "verdicts"), ["/nonexistent", "--out", "v.png"], "summary.json",
                       id="verdicts missing folder"),
          pytest.param((dem_main, "paraview"), ["/nonexistent"], "/nonexistent", id="paraview missing result")]


def _tables(tmp_path):
    good = "L,mu,theta_end,dtheta\n6,0.5,2,0.01\n"
    files = {"TABLE": good, "BADCOLUMN": "L,nosuch\n6,1\n", "ALLBAD": "L,mu\n1,0.5\n6,-1\n"}
    paths = {k: tmp_path / f"{k.lower()}.csv" for k in files}
    for k, text in files.items():
        paths[k].write_text(text)
    paths["LATIN1"] = tmp_path / "latin1.csv"
    paths["LATIN1"].write_bytes("L,mu\n6,0.5 # \xe9t\xe9\n".encode("latin-1"))
    return {k: str(v) for k, v in paths.items()}


@pytest.mark.parametrize("cmd,args,needle", CASES)
def test_bad_input_is_one_line_naming_the_option_exit_2_nothing_written(tmp_path, capsys, cmd, args, needle):
    main, sub = cmd
    tables = _tables(tmp_path)
    args = [tables.get(a, a) for a in args]
    out = tmp_path / "out"
    argv = [sub, *args]
    if sub not in ("install", "verdicts") and "--out" not in args:
        argv += ["--out", str(out)]
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own checks (types, choices)
        code = e.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2, (code, err)
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert needle in err[0] or needle.replace("_", "-") in err[0], err[0]
    assert not out.exists(), "a refused request wrote its output folder"
