"""Example 2: microscopic shear zones on a small scene, drawn as in Fig. 3(c) of the paper."""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from linmodel import Scene, infra, simulate
from linmodel.figures import fig_slip


def main(out="ex02_slip_map.png", L=40, theta=16.0):
    res = simulate(Scene(L=L), theta_end=theta, dtheta=1e-3, snapshots=[theta])
    fig, ax = plt.subplots(figsize=(5, 4.4))
    fig_slip(ax, res, theta)
    fig.tight_layout()
    infra.save_figure(fig, out, dpi=100)
    print(f"wrote {out}: {res.summary['n_slipped_total']} contacts slipped, total slip "
          f"{res.summary['total_slip_end']:.1f}")
    return res


if __name__ == "__main__":
    main(*sys.argv[1:2])
