"""Throughput of sweeps: the same table of model-only scenes run serially (one process, one
after the other) and on the local Dask cluster (one single-threaded worker per core), side by
side in one run; each scene's model run from scratch both times (fresh caches).

    .venv/bin/python benchmarks/bench_sweep.py                      # six scenes at L = 100, theta 0..20
    .venv/bin/python benchmarks/bench_sweep.py --L 30 --repeats 3   # quicker

Writes ``benchmarks/results/bench_sweep.csv`` (command in its header): wall time of each way,
the ratio, and the results' equality (the two must give the same numbers).
"""
from __future__ import annotations

import argparse
import csv
import datetime
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).with_name("results")


def table(L, mus, theta_end, dtheta) -> str:
    return "L,mu,theta_end,dtheta,engines\n" + "".join(f"{L},{mu},{theta_end},{dtheta},none\n" for mu in mus)


def serial(rows, out):
    """The sweep's own tasks called one after the other in this process (no cluster)."""
    from comparisons import sweep as S

    done = []
    for row in rows:
        scene = S.row_scene(row)
        m = S.model_task(scene.to_dict(), row["theta_end"], row["dtheta"], row["method"], str(out / "cache"))
        done.append(S.compare_task(row, [m], [], str(out / "scenes" / S.row_label(row))))
    return S.results_frame(done)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mus", default="0.2,0.3,0.4,0.5,0.6,0.7")
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--dtheta", type=float, default=1e-4)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_sweep.csv")
    a = ap.parse_args(argv)
    os.environ.update({k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")})
    from comparisons import sweep as S

    mus = [float(m) for m in a.mus.split(",")]
    times = {"serial": [], "cluster": []}
    equal = True
    for _ in range(a.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            (tmp / "t.csv").write_text(table(a.L, mus, a.theta_end, a.dtheta))
            rows = S.read_table(tmp / "t.csv")
            t = time.perf_counter()
            ser = serial(rows, tmp / "serial")
            times["serial"].append(time.perf_counter() - t)
            t = time.perf_counter()
            par = S.sweep(rows, tmp / "cluster", workers=a.workers, progress=False)
            times["cluster"].append(time.perf_counter() - t)
            key = ["row", "pair", "measure"]
            a_ = ser.sort_values(key).reset_index(drop=True)[key + ["value_a"]]
            b_ = par.sort_values(key).reset_index(drop=True)[key + ["value_a"]]
            equal &= a_.equals(b_)
    med = {k: statistics.median(v) for k, v in times.items()}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with open(a.out, "w", newline="") as f:
        f.write(f"# command: python benchmarks/bench_sweep.py {' '.join(sys.argv[1:] if argv is None else argv)}\n"
                f"# date: {datetime.datetime.now().isoformat(timespec='seconds')}; machine: {platform.node()}, "
                f"{os.cpu_count()} cores; {len(mus)} model-only scenes at L = {a.L}, theta 0..{a.theta_end:g}, "
                f"dtheta {a.dtheta:g}; medians of {a.repeats}\n")
        w = csv.writer(f)
        w.writerow(["way", "workers", "seconds_median", "seconds_all", "speedup_vs_serial", "same_results"])
        w.writerow(["serial", 1, f"{med['serial']:.2f}", " ".join(f"{x:.2f}" for x in times["serial"]), "1.00", ""])
        w.writerow(["local cluster", a.workers, f"{med['cluster']:.2f}", " ".join(f"{x:.2f}" for x in times["cluster"]),
                    f"{med['serial'] / med['cluster']:.2f}", equal])
    print(a.out.read_text())


if __name__ == "__main__":
    main()
