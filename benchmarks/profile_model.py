"""Where the model's time goes: cProfile of one ``simulate`` run, with the fast stepper's
per-step candidate loop (``candidate_steps``, compiled or NumPy, and ``FastStepper._interval``'s
own time) shown beside the total; with ``--csv`` the top functions go into a CSV with the command.

    OPENBLAS_NUM_THREADS=1 python benchmarks/profile_model.py --L 100 --dtheta 1e-4 --method fast
"""
import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

from bench_model import write_csv

from linmodel import Scene, simulate


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--dtheta", type=float, default=1e-4)
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--method", default="fast")
    ap.add_argument("--kernel", default=None, help="numba or numpy (default: linmodel's choice)")
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--csv", help="write the top functions here")
    a = ap.parse_args()
    simulate(Scene(L=10), theta_end=1.0, dtheta=1e-3, kernel=a.kernel)  # numba's cache loaded outside
    pr = cProfile.Profile()
    t = time.perf_counter()
    pr.enable()
    r = simulate(Scene(L=a.L, mu=a.mu), theta_end=a.theta_end, dtheta=a.dtheta, method=a.method, kernel=a.kernel)
    pr.disable()
    total = time.perf_counter() - t
    st = pstats.Stats(pr)
    loop = sum(v[2] for k, v in st.stats.items() if k[2] in ("_interval", "candidate_steps", "numpy_steps"))
    steps = r.summary["steps_computed"]
    print(f"total {total:.2f} s, {steps} steps, {r.summary['solves']} solves, kernel {r.summary.get('kernel')}; "
          f"per-step candidate loop {loop:.2f} s = {1e6 * loop / max(steps, 1):.0f} us per step")
    st.sort_stats("tottime").print_stats(a.top)
    if a.csv:
        top = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[: a.top]
        rows = [dict(function=f"{k[0].split('/')[-1]}:{k[1]}({k[2]})", calls=v[1], tottime_s=v[2], cumtime_s=v[3],
                     share_of_total=v[2] / total) for k, v in top]
        rows.append(dict(function="TOTAL (wall, under the profiler)", calls=steps, tottime_s=total, cumtime_s=total,
                         share_of_total=1.0))
        cmd = "OPENBLAS_NUM_THREADS=1 python benchmarks/profile_model.py " + " ".join(sys.argv[1:])
        write_csv(Path(a.csv), rows, cmd + f"   (solves {r.summary['solves']}, "
                  f"kernel {r.summary.get('kernel')})")


if __name__ == "__main__":
    main()
