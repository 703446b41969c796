"""Example 1: the onset of slip in closed form, and the paper loop that finds it by stepping.

Before any contact breaks the state is linear in theta, so the first contact to reach the
Coulomb limit and its theta follow without stepping (linmodel.coulomb.onset_per_contact).
"""
from linmodel import Scene, simulate


def main(L=30, dtheta=1e-3):
    res = simulate(Scene(L=L), theta_end=4.0, dtheta=dtheta)
    c = res.summary["onset_contact"]
    print(f"L = {L}: onset theta exact {res.onset_theta_exact:.6f}, stepped {res.onset_theta:.4f} "
          f"(dtheta = {dtheta}); first contact ({c['i']}, {c['j']}) {c['dir']}, depth {c['depth']}")
    return res


if __name__ == "__main__":
    main()
