#!/usr/bin/env python3
"""Plots the history of one or more examples/column_collapse runs against time: the front (the
furthest particle on the base and at any height, from the run's VTU series), the largest speed,
the kinetic energy and the volume change.

    /usr/bin/python3 tools/plot_column_history.py OUT.png LABEL=DIR [LABEL=DIR ...]

The split is at the last "=", so labels may contain "=" (e.g. "c = 5 kPa=column_out").

DIR is a run's --out directory. history.csv there has one row per step with the columns of
StepRecord::csv_header (include/coneflow/pfem/step_record.hpp): time_s, max_velocity_m_s,
kinetic_energy_j and volume_change are read from it. The front is not a history column: it is
measured on DIR/column_NNNN.vtu (step 0 included) where they exist, at the output steps only.
Needs numpy and matplotlib (Debian: python3-numpy, python3-matplotlib).
"""
import csv
import glob
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

COLUMNS = ("step", "time_s", "max_velocity_m_s", "kinetic_energy_j", "volume_change")


def read_history(directory):
    """{column: [value per step]} for COLUMNS, with the initial state (t = 0, at rest) first."""
    path = os.path.join(directory, "history.csv")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise SystemExit("%s: no column %s (it has: %s)" % (path, ", ".join(missing),
                                                                ", ".join(reader.fieldnames or [])))
        rows = list(reader)
    if not rows:
        raise SystemExit("%s: no steps" % path)
    columns = {c: [0.0] + [float(r[c]) for r in rows] for c in COLUMNS}
    return columns


def read_front(directory, history):
    """(times, front x on the base, furthest x) from the run's VTU series: the largest x of a
    node on the base z = 0 (within 1 mm; the base is no-slip, so a node that reaches it stays:
    the example's deposit_length_m), and the largest x of any node (the toe before it lands)."""
    from plot_column_profile import read_vtu

    time_of_step = dict(zip((int(s) for s in history["step"]), history["time_s"]))
    times, fronts, furthest = [], [], []
    for path in sorted(glob.glob(os.path.join(directory, "column_[0-9][0-9][0-9][0-9].vtu"))):
        step = int(re.search(r"_(\d{4})\.vtu$", path).group(1))
        if step not in time_of_step:
            continue
        x = read_vtu(path)[("Points", "Points")]
        base = x[:, 2] < 1e-3
        times.append(time_of_step[step])
        fronts.append(float(x[base, 0].max()))
        furthest.append(float(x[:, 0].max()))
    return times, fronts, furthest


def main(argv):
    if len(argv) < 3 or any("=" not in a for a in argv[2:]):
        raise SystemExit(__doc__)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = []
    for a in argv[2:]:
        label, directory = a.rsplit("=", 1)
        h = read_history(directory)
        runs.append((label, h, read_front(directory, h)))
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), constrained_layout=True)
    for name, h, (tf, xf, xmax) in runs:
        line, = axes[0].plot(tf, xf, marker=".", label=name + ": on the base")
        axes[0].plot(tf, xmax, ls="--", color=line.get_color(), label=name + ": any height")
        axes[1].plot(h["time_s"], h["max_velocity_m_s"], marker=".", label=name)
        axes[2].semilogy(h["time_s"][1:], h["kinetic_energy_j"][1:], marker=".", label=name)
        axes[3].plot(h["time_s"], [100 * v for v in h["volume_change"]], marker=".", label=name)
    labels = ["front: furthest particle [m]", "largest speed [m/s]",
              "kinetic energy [J]", "volume change [%]"]
    for ax, label in zip(axes, labels):
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("examples/column_collapse: history of the soil column (history.csv, VTU series)")
    fig.savefig(argv[1], dpi=110)


if __name__ == "__main__":
    main(sys.argv)
