#!/usr/bin/env python3
"""Slump of examples/slump runs against the published slump-test relations.

    /usr/bin/python3 tools/plot_slump.py OUT.png RUN.json [RUN.json ...]

Each RUN.json is the --json output of examples/slump. Plots the dimensionless slump s' = slump/H
against the dimensionless yield stress t' = tau/(rho g H) with

- Pashias et al. (1996, J. Rheol. 40(6) 1179), cylinder, from Murata's analysis:
  s' = 1 - 2 t' (1 - ln(2 t')) with t' the yield stress in shear of a Tresca material, so that
  an axial stress 2 tau_y yields. coneflow's Bingham yields at sqrt(J2) = tau_y, i.e. at an axial
  stress sqrt(3) tau_y: the relation is drawn against t' = (sqrt(3)/2) tau_y / (rho g H).
- Roussel & Coussot (2005, J. Rheol. 49(3) 705), the spreading limit (final radius much larger
  than the height): R = (225 rho g Omega^2 / (128 pi^2 tau))^(1/5), Omega the volume, printed
  for each run next to the computed spread radius (same Tresca/von Mises conversion).

Prints a table (tau_y, t', computed s', Pashias s', computed and Roussel-Coussot spread radius).
Needs matplotlib (Debian python3-matplotlib).
"""
import json
import math
import sys


def pashias(t):
    """Pashias et al. 1996: dimensionless slump of a cylinder, t = tau/(rho g H) in (0, 0.5)."""
    return 1 - 2 * t * (1 - math.log(2 * t))


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    out, runs = argv[1], [json.load(open(p)) for p in argv[2:]]
    rows = []
    for r in runs:
        rho_g_h = r["density_kg_m3"] * 9.81 * r["height_m"]
        t_tresca = math.sqrt(3) / 2 * r["yield_stress_pa"] / rho_g_h
        s = r["slump_m"] / r["height_m"]
        shape = r["shape"]
        # Full column's volume (the example meshes a quarter).
        if shape == "cylinder":
            volume = math.pi * r["radius_m"] ** 2 * r["height_m"]
        else:
            volume = (2 * r["radius_m"]) ** 2 * r["height_m"]
        tau_tresca = math.sqrt(3) / 2 * r["yield_stress_pa"]
        r_rc = (225 * r["density_kg_m3"] * 9.81 * volume ** 2 /
                (128 * math.pi ** 2 * tau_tresca)) ** 0.2 if tau_tresca > 0 else float("inf")
        rows.append((r, t_tresca, s, pashias(t_tresca) if 0 < t_tresca < 0.5 else 0.0, r_rc))
    print("%-8s %8s %7s %6s %8s %9s %10s %10s %6s %6s" % (
        "shape", "tau_y", "t'", "el", "dt", "s' coneflow", "s' Pashias", "R coneflow", "R R&C",
        "steps"))
    for r, t, s, sp, rrc in rows:
        print("%-8s %8.1f %7.4f %6d %8.4f %9.4f %10.4f %10.4f %6.4f %6d" % (
            r["shape"], r["yield_stress_pa"], t, r["initial_elements"], r["dt_s"], s, sp,
            r["spread_radius_m"], rrc, len(r["steps"])))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    ts = [0.005 + i * 0.0025 for i in range(198)]
    ax.plot(ts, [pashias(t) for t in ts], color="0.3", label="Pashias et al. (1996)")
    for r, t, s, sp, rrc in rows:
        ax.plot([t], [s], "o" if r["shape"] == "cylinder" else "s",
                label="coneflow %s, %d el., dt %g s" % (r["shape"], r["initial_elements"],
                                                        r["dt_s"]))
    ax.set_xlabel("tau / (rho g H)  (Tresca, = (sqrt3/2) tau_y / (rho g H))")
    ax.set_ylabel("slump / H")
    ax.set_xlim(0, 0.5)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=6)
    for r, t, s, sp, rrc in rows:
        prof = r["profile"]
        bx.plot([p[0] for p in prof], [p[1] for p in prof],
                label="tau_y = %g Pa, %d el., dt %g s" % (r["yield_stress_pa"],
                                                           r["initial_elements"], r["dt_s"]))
    H, R = runs[0]["height_m"], runs[0]["radius_m"]
    bx.plot([0, R, R], [H, H, 0], color="0.6", ls="--", lw=1, label="initial")
    bx.set_xlabel("r [m]")
    bx.set_ylabel("surface height [m]")
    bx.set_aspect("equal")
    bx.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv)
