#!/usr/bin/env python3
"""Draws the slip surface of examples/slope --fos from its --slip-csv output (element centroids
and the slip field: equivalent plastic strain or mechanism speed, unit maximum).

    /usr/bin/python3 tools/plot_slope_slip.py OUT.png SLIP.csv [TITLE]

Plane slope: the elements' centroids in the x-z plane coloured by the slip field. Corner slope:
two panels, the plan (x-y) with each column's largest slip, and the vertical section along the
corner's diagonal x = y (elements within one cell of it). Needs numpy and matplotlib (Debian:
python3-numpy, python3-matplotlib).
"""
import sys

import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    out, path = sys.argv[1], sys.argv[2]
    title = sys.argv[3] if len(sys.argv) > 3 else path
    d = np.genfromtxt(path, delimiter=",", names=True)
    x, y, z, s = d["x"], d["y"], d["z"], d["slip"]
    plane = np.ptp(y) < 0.5 * np.ptp(x) and len(np.unique(np.round(y, 6))) <= 6
    if plane:
        fig, ax = plt.subplots(figsize=(8, 3.4))
        order = np.argsort(s)
        sc = ax.scatter(x[order], z[order], c=s[order], s=14, cmap="inferno_r", vmin=0, vmax=1)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.set_aspect("equal")
        fig.colorbar(sc, ax=ax, label="slip (unit max)")
    else:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.4))
        order = np.argsort(s)
        sc = a1.scatter(x[order], y[order], c=s[order], s=10, cmap="inferno_r", vmin=0, vmax=1)
        a1.set_xlabel("x [m]")
        a1.set_ylabel("y [m]")
        a1.set_aspect("equal")
        a1.set_title("plan (largest on top)")
        band = np.abs(x - y) < 0.08 * np.ptp(x)
        r = (x[band] + y[band]) / np.sqrt(2)
        o2 = np.argsort(s[band])
        a2.scatter(r[o2], z[band][o2], c=s[band][o2], s=14, cmap="inferno_r", vmin=0, vmax=1)
        a2.set_xlabel("distance along x = y [m]")
        a2.set_ylabel("z [m]")
        a2.set_aspect("equal")
        a2.set_title("section on the corner's diagonal")
        fig.colorbar(sc, ax=[a1, a2], label="slip (unit max)")
    fig.suptitle(title, fontsize=9)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    return 0


if __name__ == "__main__":
    sys.exit(main())
