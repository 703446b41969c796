"""Example 5: the reduced equations of Sec. 4 as a solver, against the full lattice model.

At fixed mu' = sqrt(2/k_t) mu, the reduced loop (eqs. (24)-(25)) and the full loop are run on the
same scene to theta = 2 theta_1 (theta_1 = 2 mu g_eta / k_t, the surface onset of eq. (25)), and
their eta slip fields are compared contact by contact. The difference shrinks as k_t -> 0.
"""
from linmodel.reduced import beta_c
from linmodel.reduced.checks import scene_at, slip_field_errors


def main(mup=2.236, L=20, kts=(0.1, 0.01)):
    rows = []
    for kt in kts:
        r = slip_field_errors(scene_at(mup, kt, L=L), fractions=(2.0,), steps_per_unit=200)[0]
        rows.append((kt, r["err_interior"], r["onset_full"], r["onset_reduced"]))
        print(f"k_t = {kt:g}: slip field, reduced vs full (interior): {r['err_interior']:.4f}; "
              f"onset / theta_1: full {r['onset_full']:.4f}, reduced {r['onset_reduced']:.4f}")
    print(f"mu' = {mup}: most unstable slope beta_c = {beta_c(mup):.4f} (d xi / d eta')")
    return rows


if __name__ == "__main__":
    main()
