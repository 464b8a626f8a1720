#!/usr/bin/env python3
"""Draws the front face (y = 0) of examples/column_collapse outputs: the nodes of that face at
chosen steps, coloured by the equivalent plastic strain, over the initial outline.

    /usr/bin/python3 tools/plot_column_profile.py OUT.png DIR STEP [STEP ...]

DIR is a run's --out directory; STEP numbers pick DIR/column_NNNN.vtu. Reads the VTU files that
io/write_solid.hpp writes (appended base64 blocks, UInt64 headers) without VTK. Needs numpy and
matplotlib (Debian: python3-numpy, python3-matplotlib).
"""
import base64
import os
import re
import sys

import numpy as np

ARRAY = re.compile(r'<DataArray type="(\w+)" Name="([^"]+)"(?: NumberOfComponents="(\d+)")? '
                   r'format="appended" offset="(\d+)"/>')
SECTION = re.compile(r"<(PointData|CellData|Points|Cells)>")


def read_vtu(path):
    """Returns {(section, name): array} for the appended arrays of one .vtu file."""
    with open(path, encoding="ascii") as f:
        text = f.read()
    start = text.index("<AppendedData")
    data = text[text.index("_", start) + 1:text.index("</AppendedData>")].strip()
    arrays, section = {}, None
    entries = []
    for line in text[:start].splitlines():
        m = SECTION.search(line)
        if m:
            section = m.group(1)
        a = ARRAY.search(line)
        if a:
            entries.append((section, a.group(2), a.group(1), int(a.group(3) or 1), int(a.group(4))))
    offsets = sorted(e[4] for e in entries) + [len(data)]
    for section, name, kind, components, offset in entries:
        end = offsets[offsets.index(offset) + 1]
        raw = base64.b64decode(data[offset:end])
        count = int(np.frombuffer(raw[:8], dtype="<u8")[0])
        dtype = {"Float64": "<f8", "Int64": "<i8", "UInt8": "u1"}[kind]
        values = np.frombuffer(raw[8:8 + count], dtype=dtype)
        arrays[(section, name)] = values.reshape(-1, components) if components > 1 else values
    return arrays


def main(argv):
    if len(argv) < 4:
        raise SystemExit(__doc__)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, directory, steps = argv[1], argv[2], [int(s) for s in argv[3:]]
    frames = [read_vtu(os.path.join(directory, "column_%04d.vtu" % k)) for k in steps]
    top = max(1e-6, max(float(a[("PointData", "equivalent plastic strain [-]")].max()) for a in frames))
    fig, axes = plt.subplots(len(steps), 1, figsize=(7.5, 1.9 * len(steps) + 0.5), squeeze=False)
    for ax, step, a in zip(axes[:, 0], steps, frames):
        x = a[("Points", "Points")]
        u = a[("PointData", "displacement [m]")]
        eq = a[("PointData", "equivalent plastic strain [-]")]
        front = np.abs(x[:, 1] - u[:, 1]) < 1e-9  # initially on y = 0 (rollers keep it there)
        ax.plot([0, 4, 4, 0], [0, 0, 2, 2], color="0.6", lw=1, ls="--")
        sc = ax.scatter(x[front, 0], x[front, 2], c=eq[front], s=9, cmap="viridis", vmin=0,
                        vmax=top)
        ax.set_aspect("equal")
        ax.set_xlim(-0.1, max(4.6, float(x[:, 0].max()) + 0.1))
        ax.set_ylim(-0.1, 2.2)
        ax.set_title("step %d" % step, fontsize=9)
    fig.subplots_adjust(left=0.07, right=0.86, top=0.95, bottom=0.08, hspace=0.35)
    fig.colorbar(sc, cax=fig.add_axes([0.89, 0.15, 0.025, 0.7]), label="equivalent plastic strain")
    axes[-1, 0].set_xlabel("x [m]")
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv)
