"""Where the model's time goes: cProfile of one ``simulate`` run, with the fast stepper's
per-step candidate loop (the body of ``FastStepper._interval`` outside the calls it makes) shown
beside the total.

    python benchmarks/profile_model.py --L 100 --dtheta 1e-4 --method fast
"""
import argparse
import cProfile
import pstats
import time

from linmodel import Scene, simulate


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--dtheta", type=float, default=1e-4)
    ap.add_argument("--theta-end", type=float, default=20.0)
    ap.add_argument("--method", default="fast")
    ap.add_argument("--top", type=int, default=12)
    a = ap.parse_args()
    pr = cProfile.Profile()
    t = time.perf_counter()
    pr.enable()
    r = simulate(Scene(L=a.L, mu=a.mu), theta_end=a.theta_end, dtheta=a.dtheta, method=a.method)
    pr.disable()
    total = time.perf_counter() - t
    st = pstats.Stats(pr)
    own = sum(v[2] for k, v in st.stats.items() if k[2] == "_interval")
    steps = r.summary["steps_computed"]
    print(f"total {total:.2f} s, {steps} steps, {r.summary['solves']} solves; per-step candidate loop "
          f"(_interval's own time) {own:.2f} s = {1e6 * own / max(steps, 1):.0f} us per step")
    st.sort_stats("tottime").print_stats(a.top)


if __name__ == "__main__":
    main()
