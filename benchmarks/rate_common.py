"""What the YADE and LIGGGHTS rate benchmarks share: the model's onset, the per-snapshot rows
comparing a run at the chosen rate with one at half of it, and the CSV they are written to."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from linmodel import simulate

RESULTS = Path(__file__).with_name("results")
FIELDS = ["theta", "quantity", "at_rate", "at_half", "rel_change", "model", "note"]


def model_onset(scene):
    """The model's exact onset (closed form, no stepping)."""
    return simulate(scene, theta_end=0.0).onset_theta_exact


def rel_l2(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b)) if np.linalg.norm(b) > 0 else float("nan")


def snapshot_rows(r1, r2, sliding_note):
    """Per snapshot theta: Fn and Ft change (rel. L2), wall torque, sliding contacts
    (``sliding_note(c1, c2)`` says more about them), unbalanced force."""
    rows = []
    h1, h2 = r1.history(), r2.history()
    for th in r1.thetas:
        c1, c2 = r1.contacts(th), r2.contacts(th)
        g1 = h1.loc[np.isclose(h1.theta, th)].iloc[0]
        g2 = h2.loc[np.isclose(h2.theta, th)].iloc[0]
        rows.append(dict(theta=th, quantity="Fn_relL2", at_rate="", at_half="",
                         rel_change=rel_l2(c1.Fn.to_numpy(), c2.Fn.to_numpy()), model="", note=""))
        rows.append(dict(theta=th, quantity="Ft_relL2", at_rate="", at_half="",
                         rel_change=rel_l2(c1.Ft.to_numpy(), c2.Ft.to_numpy()), model="", note=""))
        rows.append(dict(theta=th, quantity="torque_row", at_rate=g1.torque_row, at_half=g2.torque_row,
                         rel_change=(g1.torque_row - g2.torque_row) / g2.torque_row, model="", note=""))
        rows.append(dict(theta=th, quantity="n_sliding", at_rate=int(c1.sliding.sum()),
                         at_half=int(c2.sliding.sum()), rel_change="", model="", note=sliding_note(c1, c2)))
        rows.append(dict(theta=th, quantity="unbalanced", at_rate=g1.unbalanced, at_half=g2.unbalanced,
                         rel_change="", model="", note=""))
    return rows


def write_rows(rows, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    print(out.read_text())
    return out
