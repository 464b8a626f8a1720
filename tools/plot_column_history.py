#!/usr/bin/env python3
"""Plots the history.csv of one or more examples/column_collapse runs: front position, settlement
of the free top corner and largest equivalent plastic strain against time.

    /usr/bin/python3 tools/plot_column_history.py OUT.png LABEL=DIR [LABEL=DIR ...]

The split is at the last "=", so labels may contain "=" (e.g. "c = 5 kPa=column_out").

DIR is a run's --out directory (it holds history.csv). Needs matplotlib (Debian: python3-matplotlib).
"""
import csv
import os
import sys


def read_history(directory):
    path = os.path.join(directory, "history.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit("%s: no steps" % path)
    columns = {}
    for key in ("time_s", "front_x_m", "crest_drop_m", "max_eq_plastic", "min_dihedral_deg"):
        try:
            columns[key] = [0.0 if key != "front_x_m" else 4.0] + [float(r[key]) for r in rows]
        except (KeyError, ValueError) as e:
            raise SystemExit("%s: column %s: %s" % (path, key, e))
    columns["time_s"][0] = 0.0
    columns["min_dihedral_deg"][0] = columns["min_dihedral_deg"][1]
    return columns


def main(argv):
    if len(argv) < 3 or any("=" not in a for a in argv[2:]):
        raise SystemExit(__doc__)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(a.rsplit("=", 1)[0], read_history(a.rsplit("=", 1)[1])) for a in argv[2:]]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    panels = [("front_x_m", "front x [m]"), ("crest_drop_m", "settlement of the top corner [m]"),
              ("max_eq_plastic", "largest equivalent plastic strain [-]")]
    for ax, (key, label) in zip(axes, panels):
        for name, h in runs:
            ax.plot(h["time_s"], h[key], marker=".", label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend()
    fig.suptitle("examples/column_collapse: the paper's soil column on its initial mesh (864 P2P1 tetrahedra)")
    fig.savefig(argv[1], dpi=110)


if __name__ == "__main__":
    main(sys.argv)
