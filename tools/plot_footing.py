#!/usr/bin/env python3
"""Plots the load-penetration curves of examples/footing_penetration runs (their --json files):
q / c = force / (c B thickness) against penetration / B, with 2 + pi and each run's limit
analysis on the same mesh as dashed lines.

    /usr/bin/python3 tools/plot_footing.py OUT.png LABEL=FILE.json [LABEL=FILE.json ...]

The split is at the last "=". Needs matplotlib (Debian: python3-matplotlib).
"""
import json
import math
import sys


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for spec in argv[2:]:
        label, _, path = spec.rpartition("=")
        if not label:
            raise SystemExit("%s: expected LABEL=FILE.json" % spec)
        with open(path) as f:
            run = json.load(f)
        # the example's B and thickness [m] (runs before layer_m was written: 0.1 m)
        c, b, layer = run["cohesion_pa"], 1.0, run.get("layer_m", 0.1)
        pts = run["load_displacement"]
        line, = ax.plot([p / b for p, _ in pts], [f / (c * b * layer) for _, f in pts],
                        marker=".", label="%s (%d tets)" % (label, run["elements"]))
        ax.axhline(run["limit_analysis_over_cB"], color=line.get_color(), ls="--", lw=0.8)
    ax.axhline(2 + math.pi, color="k", ls=":", lw=1, label="2 + $\\pi$")
    ax.set_xlabel("penetration / B")
    ax.set_ylabel("q / c")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("strip footing, weightless soil (dashed: limit analysis, same mesh)", fontsize=9)
    fig.tight_layout()
    fig.savefig(argv[1], dpi=120)


if __name__ == "__main__":
    main(sys.argv)
