#!/usr/bin/env python3
"""Draws a slope run-out of examples/slope --rf next to the static slip surface of the limit
analysis (examples/slope --fos --method limit), both from their --slip-csv outputs, and the
largest speed per step from the run-outs' --json outputs.

    /usr/bin/python3 tools/plot_slope_runout.py section OUT.png STATIC.csv RUNOUT.csv [TITLE]
    /usr/bin/python3 tools/plot_slope_runout.py speed OUT.png LABEL=RUN.json [LABEL=RUN.json ...]
    /usr/bin/python3 tools/plot_slope_runout.py utilisation RUN_DIR/slope_0000.vtu

(LABEL=PATH: split at the last "=", so a label may contain one; the time axis is the step
number times dt_s, so it assumes no halved step.)

section: two panels of the vertical section along the corner's diagonal x = y (elements whose
centroid is within one cell of it; a plane slope: every element, in x-z), the distance along
the diagonal s = (x + y) / sqrt(2) against z. Left: the static slip field (mechanism speed, unit
maximum) on the initial mesh; right: the run-out's equivalent plastic strain on the final
(deformed, remeshed) mesh, on a logarithmic scale; below, if the run-out's CSV has ux, uy
(examples/slope --rf writes them), its horizontal displacement in plan. speed: the largest nodal speed after each
step against time. utilisation: prints the cells' yield utilisation (sqrt(J2) over the cone's
strength at that mean stress: above 1 is outside the reduced cone) of a VTU file. Needs numpy and matplotlib (Debian: python3-numpy, python3-matplotlib).
"""
import json
import sys

import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402


def section(path, column):
    d = np.genfromtxt(path, delimiter=",", names=True)
    x, y, z, f = d["x"], d["y"], d["z"], d[column]
    plane = len(np.unique(np.round(y, 6))) <= 6 and np.ptp(y) < 0.5 * np.ptp(x)
    if plane:
        return x, z, f, "x [m]"
    # One cell either side of the diagonal: the cell size from the number of elements.
    volume = np.ptp(x) * np.ptp(y) * np.ptp(z)
    h = (volume / len(x)) ** (1.0 / 3.0)
    keep = np.abs(x - y) < 1.5 * h
    return (x[keep] + y[keep]) / np.sqrt(2), z[keep], f[keep], "s = (x + y)/sqrt(2) [m]"


def plot_plan(ax, runout_csv):
    """The run-out's horizontal displacement per element at its initial place (centroid minus
    its mean displacement), in plan."""
    d = np.genfromtxt(runout_csv, delimiter=",", names=True)
    x0, y0 = d["x"] - d["ux"], d["y"] - d["uy"]
    uh = np.hypot(d["ux"], d["uy"])
    order = np.argsort(uh)
    sc = ax.scatter(x0[order], y0[order], c=uh[order], s=8, cmap="viridis")
    ax.set_title("run-out: horizontal displacement, in plan")
    ax.set_xlabel("x [m] (initial)")
    ax.set_ylabel("y [m] (initial)")
    ax.set_aspect("equal")
    plt.colorbar(sc, ax=ax, label="|u_h| [m]")


def plot_section(out, static_csv, runout_csv, title):
    names = np.genfromtxt(runout_csv, delimiter=",", names=True, max_rows=1).dtype.names
    if "ux" in names:
        fig = plt.figure(figsize=(12, 8.4))
        a1 = fig.add_subplot(2, 2, 1)
        a2 = fig.add_subplot(2, 2, 2, sharey=a1)
        plot_plan(fig.add_subplot(2, 2, 3), runout_csv)
    else:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    s, z, f, label = section(static_csv, "slip")
    order = np.argsort(f)
    sc = a1.scatter(s[order], z[order], c=f[order], s=10, cmap="inferno_r", vmin=0, vmax=1)
    a1.set_title("limit analysis at RF = FOS: mechanism speed")
    a1.set_xlabel(label)
    a1.set_ylabel("z [m]")
    fig.colorbar(sc, ax=a1, label="speed (unit max)")
    s, z, f, label = section(runout_csv, "equivalent_plastic_strain")
    f = np.maximum(f, 1e-4)
    order = np.argsort(f)
    sc = a2.scatter(s[order], z[order], c=f[order], s=10, cmap="inferno_r",
                    norm=mcolors.LogNorm(vmin=1e-4, vmax=max(1e-3, f.max())))
    a2.set_title("run-out at its end: equivalent plastic strain")
    a2.set_xlabel(label)
    fig.colorbar(sc, ax=a2, label="equivalent plastic strain [-]")
    for a in (a1, a2):
        a.set_aspect("equal")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=130)


def plot_speed(out, runs):
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for spec in runs:
        label, path = spec.rsplit("=", 1)
        with open(path) as f:
            d = json.load(f)
        v = np.array(d["max_velocity_m_s"])
        t = d["dt_s"] * np.arange(1, len(v) + 1)
        ax.semilogy(t, np.maximum(v, 1e-12), label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("largest nodal speed [m/s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=130)


def read_vtu(path):
    """The Float64 DataArrays of a VTU file written by io/vtu_writer.hpp (appended base64, each
    block a UInt64 byte count and the data encoded together): name -> list (point, cell)."""
    import base64
    import re
    import struct
    text = open(path, "rb").read().decode("latin1")
    tag = '<AppendedData encoding="base64">'
    data = text[text.index(tag) + len(tag):]
    data = data[data.index("_") + 1:]
    arrays = {}
    pattern = (r'<DataArray type="Float64" Name="([^"]+)"(?: NumberOfComponents="(\d+)")? '
               r'format="appended" offset="(\d+)"')
    for m in re.finditer(pattern, text):
        name, nc, off = m.group(1), int(m.group(2) or 1), int(m.group(3))
        n = struct.unpack("<Q", base64.b64decode(data[off:off + 12])[:8])[0]
        raw = base64.b64decode(data[off:off + ((n + 8 + 2) // 3) * 4])[8:8 + n]
        a = np.frombuffer(raw, dtype="<f8")
        arrays.setdefault(name, []).append(a.reshape(-1, nc) if nc > 1 else a)
    return arrays


def print_utilisation(path):
    """Statistics of the cells' yield utilisation of one VTU file (e.g. the initial state)."""
    u = read_vtu(path)["yield utilisation [-]"][-1]
    print("%s: %d cells, yield utilisation min %.3f median %.3f max %.3f, above 1: %.0f%%" %
          (path, len(u), u.min(), np.median(u), u.max(), 100 * np.mean(u > 1.0001)))


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "utilisation":
        print_utilisation(sys.argv[2])
        return 0
    if len(sys.argv) < 4 or sys.argv[1] not in ("section", "speed"):
        print(__doc__, file=sys.stderr)
        return 2
    if sys.argv[1] == "section":
        if len(sys.argv) < 5:
            print(__doc__, file=sys.stderr)
            return 2
        plot_section(sys.argv[2], sys.argv[3], sys.argv[4],
                     sys.argv[5] if len(sys.argv) > 5 else "")
    else:
        plot_speed(sys.argv[2], sys.argv[3:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
