"""Example 3: Sec. 4's reduced equations against the full lattice model.

As k_t -> 0 with mu' = sqrt(2/k_t) mu fixed, the onset approaches the reduced model's
uniform-shear result theta_c = 2 mu g_eta / k_t; beta_c gives the most unstable zone slope.
"""
import numpy as np

from linmodel import Scene, simulate
from linmodel.reduced import beta_c, uniform_shear_onset


def main(mup=2.236, L=30):
    rows = []
    for kt in (0.1, 0.01, 0.001):
        sc = Scene(L=L, kt=kt, mu=mup * np.sqrt(kt / 2))
        full = simulate(sc, theta_end=0, dtheta=1e-3).onset_theta_exact
        rows.append((kt, full, uniform_shear_onset(sc)))
        print(f"k_t = {kt:g}: onset full {full:.4f}, reduced {rows[-1][2]:.4f}, ratio {full / rows[-1][2]:.4f}")
    print(f"mu' = {mup}: beta_c = {beta_c(mup):.4f} (zones tilted atan(beta_c) = "
          f"{np.degrees(np.arctan(beta_c(mup))):.1f} deg from eta in the reduced variables)")
    return rows


if __name__ == "__main__":
    main()
