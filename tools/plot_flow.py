#!/usr/bin/env python3
"""Pictures of a PFEM run (examples/column_collapse or examples/slump) from its VTU series.

    /usr/bin/python3 tools/plot_flow.py snapshots OUT.png DIR NAME FIELD STEP [STEP ...]
    /usr/bin/python3 tools/plot_flow.py profiles OUT.png DIR NAME STEP [STEP ...]

snapshots: the body's face on the plane y = 0 (the column's front roller, the slump's symmetry
plane) at the given steps, its triangles coloured by FIELD: "velocity" (speed [m/s], the paper's
Fig. 7c) or "plastic" (equivalent plastic strain, Fig. 7d); one panel per step, one colour scale.
profiles: the body's outline on the plane y = 0 (its highest point above each x) at the given
steps, one curve per step, with the initial outline.

DIR is the run's --out directory, NAME the series' base name (column, slump): the steps are read
from DIR/NAME_NNNN.vtu, the times from DIR/NAME.pvd. Reads the VTU files that io/write_solid.hpp
writes (tools/plot_column_profile.py's reader). Needs numpy and matplotlib (Debian python3).
"""
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_column_profile import read_vtu  # noqa: E402

FACES = ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))


def times(directory, name):
    """{step: time [s]} from the PVD series."""
    out = {}
    path = os.path.join(directory, name + ".pvd")
    if os.path.exists(path):
        for t, f in re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', open(path).read()):
            m = re.search(r"_(\d+)\.vtu", f)
            if m:
                out[int(m.group(1))] = float(t)
    return out


def frame(directory, name, step):
    return read_vtu(os.path.join(directory, "%s_%04d.vtu" % (name, step)))


def plane_triangles(a, tol=1e-7):
    """Triangles (vertex indices) of the tetrahedra's faces lying on y = 0."""
    x = a[("Points", "Points")]
    offsets = a[("Cells", "offsets")]
    per = int(offsets[0])  # 4 (linear) or 10 (quadratic tetrahedra: vertices first)
    conn = a[("Cells", "connectivity")].reshape(-1, per)[:, :4]
    on = np.abs(x[:, 1]) < tol
    tris = []
    for tet in conn:
        for f in FACES:
            v = tet[list(f)]
            if on[v].all():
                tris.append(v)
    return np.array(tris, dtype=int).reshape(-1, 3)


def field_values(a, field):
    if field == "velocity":
        return np.linalg.norm(a[("PointData", "velocity [m/s]")], axis=1), "speed [m/s]"
    if field == "plastic":
        return a[("PointData", "equivalent plastic strain [-]")], "equivalent plastic strain [-]"
    raise SystemExit("FIELD must be velocity or plastic, not %r" % field)


def snapshots(out, directory, name, field, steps):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    t = times(directory, name)
    frames = [frame(directory, name, k) for k in steps]
    vals = [field_values(a, field)[0] for a in frames]
    label = field_values(frames[0], field)[1]
    top = max(1e-9, max(float(v.max()) for v in vals))
    xs = [a[("Points", "Points")] for a in frames]
    xmax = max(float(x[:, 0].max()) for x in xs)
    zmax = max(float(x[:, 2].max()) for x in xs)
    width = 7.5
    tall = zmax > 0.6 * xmax  # a tall body (the slump): panels side by side
    if tall:
        fig, axes = plt.subplots(1, len(steps), figsize=(2.4 * len(steps) + 1.2, 3.4),
                                 squeeze=False)
        panels = axes[0, :]
    else:
        panel_h = max(1.2, width * 0.85 * zmax / max(xmax, 1e-9))
        fig, axes = plt.subplots(len(steps), 1, figsize=(width, panel_h * len(steps) + 0.6),
                                 squeeze=False)
        panels = axes[:, 0]
    for ax, step, a, v, x in zip(panels, steps, frames, vals, xs):
        tri = plane_triangles(a)
        pc = ax.tripcolor(Triangulation(x[:, 0], x[:, 2], tri), v, shading="gouraud",
                          cmap="viridis", vmin=0, vmax=top)
        ax.set_aspect("equal")
        ax.set_xlim(-0.02 * xmax, 1.03 * xmax)
        ax.set_ylim(-0.02 * zmax, 1.05 * zmax)
        ax.set_title("step %d, t = %.2f s" % (step, t.get(step, float("nan"))), fontsize=9)
    panels[-1].set_xlabel("x [m]")
    if tall:
        fig.subplots_adjust(left=0.06, right=0.86, top=0.9, bottom=0.14, wspace=0.35)
    else:
        fig.subplots_adjust(left=0.08, right=0.85, top=0.95, bottom=0.07, hspace=0.4)
    fig.colorbar(pc, cax=fig.add_axes([0.88, 0.15, 0.025, 0.7]), label=label)
    fig.savefig(out, dpi=110)


def surface_profile(a, stations):
    """Height of the body's outline on the plane y = 0 at each station x: the highest point of
    the vertical line x = station inside the plane's triangles (NaN where there is none)."""
    x = a[("Points", "Points")]
    top = np.full(len(stations), np.nan)
    for tri in plane_triangles(a):
        p = x[tri][:, [0, 2]]
        for i, j in ((0, 1), (1, 2), (2, 0)):
            (xa, za), (xb, zb) = p[i], p[j]
            lo, hi = min(xa, xb), max(xa, xb)
            if hi - lo < 1e-12:
                continue
            sel = (stations >= lo) & (stations <= hi)
            z = za + (stations[sel] - xa) * (zb - za) / (xb - xa)
            top[sel] = np.fmax(top[sel], z)
    return top


def profiles(out, directory, name, steps):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = times(directory, name)
    frames = [frame(directory, name, k) for k in steps]
    x0 = frames[0][("Points", "Points")]
    xmax = max(float(a[("Points", "Points")][:, 0].max()) for a in frames)
    mid = np.linspace(0, xmax, 200)
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    L, H = float(x0[:, 0].max()), float(x0[:, 2].max())
    ax.plot([0, L, L], [H, H, 0], color="0.6", lw=1, ls="--", label="initial")
    cmap = plt.get_cmap("plasma")
    for k, (step, a) in enumerate(zip(steps, frames)):
        ax.plot(mid, surface_profile(a, mid), color=cmap(k / max(1, len(steps) - 1) * 0.9),
                label="t = %.2f s" % t.get(step, float("nan")))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_xlim(0, 1.03 * xmax)
    ax.set_ylim(0, 1.08 * H)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv):
    if len(argv) < 6:
        raise SystemExit(__doc__)
    kind = argv[1]
    if kind == "snapshots" and len(argv) >= 7:
        snapshots(argv[2], argv[3], argv[4], argv[5], [int(s) for s in argv[6:]])
    elif kind == "profiles":
        profiles(argv[2], argv[3], argv[4], [int(s) for s in argv[5:]])
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main(sys.argv)
