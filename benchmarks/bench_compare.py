"""The whole comparison from an empty cache, and the split a user waits for (issue 24): the model
side's wall time (every model run the verdict uses: the reference, its variants, the perturbed
ensemble) against the DEM side's (each engine's runs one after another, the engines side by side).

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_compare.py --L 100 --mu 0.1

is ``make compare L=100 MU=0.1 ENGINE=all`` (Fig. 4's scene, about two hours on a 2-core
machine) with a cache of its own that starts empty. One CSV row per run (its side, its seconds
when it ran) and one per total; the header gives the command, the machine and the load average
before and after. The target: the model side under the DEM side's wall time.

The whole comparison can outlast a session on a small machine. With ``--work DIR`` the
benchmark keeps its cache there; stopped before its end (a time limit, Ctrl-C), the same command
with ``--resume`` goes on from the DEM runs' checkpoints and the finished model runs. A resumed
benchmark has no single wall time: its totals are then each side's runs one after another (the
model's runs in the driver's process; each engine's runs, the longest engine's sum), each run's
time summed over its segments (a run's segments are in its ``segments.json``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from bench_model import write_csv

HERE = Path(__file__).resolve().parent


MARK = "bench_compare.json"  # in --work: the request and its sessions, so --resume goes on with the same one


def chained_seconds(summary: dict) -> tuple[float, float | None]:
    """The model side's runs one after another, and the DEM side's longest engine's runs one after
    another: the two waits with one process for the model and one per engine, from each run's own
    time (summed over its segments), whatever sessions they ran in."""
    runs = summary["each_run_seconds"]
    model = sum(r["seconds"] for r in runs if r["side"] == "model")
    engines = {}
    for r in runs:
        if r["side"] != "model":
            engines[r["side"]] = engines.get(r["side"], 0.0) + r["seconds"]
    return model, (max(engines.values()) if engines else None)


def rows_of(summary: dict, sessions: int = 1) -> list:
    """CSV rows from a comparison's summary.json: every run, then the totals, then the target
    (on the wall times when the benchmark ran in one session, else on the chained sums)."""
    rows = [dict(part="run", side=r["side"], run=r["run"], seconds=r["seconds"], segments=r.get("segments", 1),
                 lower_bound=bool(r.get("untimed_segments"))) for r in summary["each_run_seconds"]]
    model_chain, dem_chain = chained_seconds(summary)
    rows += [dict(part="total", side="model", run="model side (its runs one after another)", seconds=model_chain),
             dict(part="total", side="dem", run="DEM side (each engine's runs one after another, the longest)",
                  seconds=dem_chain)]
    if sessions == 1:
        model, dem = summary["model_side_seconds"], summary["engines_seconds"]
        rows += [dict(part="total", side="model", run="model side (wall)", seconds=model),
                 dict(part="total", side="dem", run="DEM side (wall, engines side by side)", seconds=dem),
                 dict(part="total", side="all", run="whole comparison (wall)", seconds=summary["total_seconds"])]
        what = "model side under the DEM side's wall time"
    else:
        model, dem = model_chain, dem_chain
        what = f"model side under the DEM side's, runs one after another ({sessions} sessions: no single wall time)"
    rows.append(dict(part="target", side="model", run=what, seconds=model, met=bool(dem is not None and model < dem)))
    return rows


def start_session(work: Path, request: dict, resume: bool) -> dict:
    """The benchmark's record in ``work``: a new one in an empty folder, or (``resume``) the
    stopped benchmark's, for the same request; a SystemExit with the reason otherwise."""
    mark = work / MARK
    if resume:
        if not mark.is_file():
            raise SystemExit(f"bench_compare: --resume: {work} holds no stopped benchmark ({MARK} is missing)")
        rec = json.loads(mark.read_text())
        if rec["request"] != request:
            raise SystemExit(f"bench_compare: --resume: {work} is the benchmark of {rec['request']}, not of {request}")
    else:
        if work.exists() and any(work.iterdir()):
            raise SystemExit(f"bench_compare: {work} is not empty; the benchmark starts from an empty cache "
                             f"(--resume goes on with a stopped one)")
        rec = dict(request=request, sessions=[])
    rec["sessions"].append(dict(started=time.strftime("%Y-%m-%dT%H:%M:%S"),
                                load=" ".join(f"{v:.2f}" for v in os.getloadavg())))
    work.mkdir(parents=True, exist_ok=True)
    mark.write_text(json.dumps(rec, indent=1))
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.1)
    ap.add_argument("--engine", default="all", help="'all' or engine names joined by commas")
    ap.add_argument("--work", default=None,
                    help="the benchmark's folder (its DEM and model cache, its report); empty at the start "
                         "(default: a temporary one, gone if the benchmark stops)")
    ap.add_argument("--resume", action="store_true",
                    help="go on with the benchmark stopped in --work (its checkpoints and finished runs)")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--name", default=None, help="CSV name (default: bench_compare_L{L}_mu{mu})")
    a = ap.parse_args(argv)
    if a.resume and not a.work:
        ap.error("--resume needs the --work folder of the stopped benchmark")
    from comparisons.__main__ import engines_from
    from comparisons.driver import run_compare
    from dem_reference.process import DEMError, RunStopped, interrupt_on_sigterm
    from linmodel import Scene
    from linmodel.cliargs import EXIT_FAILED, EXIT_INTERRUPTED

    engines = engines_from(a.engine)  # 'all' or names joined by commas, as comparisons run takes them
    # SIGTERM (a time limit, kill) is what Ctrl-C is: the engines checkpoint and stop instead of
    # running on without the benchmark that waits for them
    interrupt_on_sigterm()
    with tempfile.TemporaryDirectory() as td:
        work = Path(a.work) if a.work else Path(td) / "bench"
        rec = start_session(work, dict(L=a.L, mu=a.mu, engines=list(engines)), a.resume)
        try:
            summary = run_compare(Scene(L=a.L, mu=a.mu), engines=engines, out=work / "report", cache=work / "cache",
                                  overwrite=True)
        except (KeyboardInterrupt, RunStopped):
            kept = (f"its checkpoints and finished runs are kept in {work}: the same command with --resume goes on"
                    if a.work else "it ran in a temporary folder, now gone (--work DIR keeps it for a --resume)")
            print(f"bench_compare: interrupted; {kept}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except DEMError as e:
            print(f"bench_compare: a DEM run failed: {e}", file=sys.stderr)
            return EXIT_FAILED
    load1 = " ".join(f"{v:.2f}" for v in os.getloadavg())
    sessions = rec["sessions"]
    cmd = ("OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_compare.py " + " ".join(sys.argv[1:] if
           argv is None else argv) + "   (" + "; ".join(f"session {i + 1} from {x['started']}, load average {x['load']}"
                                                       for i, x in enumerate(sessions)) + f"; at the end {load1})")
    write_csv(Path(a.out) / f"{a.name or f'bench_compare_L{a.L}_mu{a.mu:g}'}.csv", rows_of(summary, len(sessions)), cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
