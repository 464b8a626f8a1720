#!/usr/bin/python3
"""The continuum answer of the end-moment cantilever: a block bent by a pure couple into an arc.

The elastica (the issue's and the paper's reference) treats the beam as an inextensible line of
constant bending stiffness EI: under M = 2 pi EI / L it closes into a circle exactly. A 3D
continuum at the paper's data (L = 20 m, h = 1 m, E = 5 GPa, nu = 0) is not that line: its fibres
strain by +-16% at the circle, and the curved fibres press on each other (the radial stress of a
curved bar, about M / (b h R)), which thins the section and lowers its bending stiffness. This
script computes the exact pure-bending state of such a continuum away from its ends, for the
material coneflow integrates: hypoelastic with the Jaumann (Hughes-Winget) rate and nu = 0, which
in pure bending (principal axes turning with the material) is the logarithmic law
sigma_i = E ln(lambda_i), i = hoop (theta), radial (r); nu = 0 decouples them.

The section is a ring sector r in [r_i, r_o] of a circle; a fibre at radius r has the hoop
stretch lambda_t = r Theta / L (Theta the total angle, L the reference length). Integrated
through the reference height Z in [0, h] (dr/dZ = lambda_r = exp(sigma_r / E)):
    d(r sigma_r)/dr = sigma_t          (radial equilibrium),  sigma_r(r_i) = sigma_r(r_o) = 0,
    b int sigma_t r dr = M             (the couple; the hoop force int sigma_t dr is then 0).
Two unknowns (r_i, Theta), two conditions; solved with scipy's fsolve on an RK4 profile.

Output: Theta / (load fraction x 2 pi) - 1, the section's current thickness, the radius of its
mid-line against EI / M, and the tip's distance from the elastica's tip over L (the two arcs'
ends compared: radius r_c vs EI/M, angle Theta vs M L / EI; exact for an arc beyond the end
zones). `--no-radial` makes the section rigid across its height (lambda_r = 1): only the
logarithmic hoop law is left, which changes the answer by (h / R)^2 / 20 only.

  /usr/bin/python3 tools/curved_beam_bending.py [--fraction F] [--no-radial] [--json]
"""

import argparse
import json
import math

import numpy as np
from scipy.optimize import fsolve


def bend(fraction, radial, length=20.0, width=0.2, height=1.0, young=5000.0, steps=4000):
    """Pure bending under M = fraction * 2 pi E I / L; returns a dict of the state."""
    inertia = width * height**3 / 12
    moment = fraction * 2 * math.pi * young * inertia / length

    def profile(r_inner, angle):
        dz = height / steps
        r, q, m = r_inner, 0.0, 0.0  # q = r sigma_r

        def rhs(r, q):
            lam_r = math.exp(q / r / young) if radial else 1.0
            return lam_r, young * math.log(r * angle / length) * lam_r

        for _ in range(steps):
            k1 = rhs(r, q)
            k2 = rhs(r + dz / 2 * k1[0], q + dz / 2 * k1[1])
            k3 = rhs(r + dz / 2 * k2[0], q + dz / 2 * k2[1])
            k4 = rhs(r + dz * k3[0], q + dz * k3[1])
            dr = dz / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            dq = dz / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            mid = r + dr / 2
            m += width * young * math.log(mid * angle / length) * mid * dr
            r, q = r + dr, q + dq
        return r, q, m

    def residual(x):
        r_outer, q, m = profile(x[0], x[1])
        return [q / r_outer / young, m / moment - 1]

    exact_radius = young * inertia / moment
    exact_angle = moment * length / (young * inertia)
    r_inner, angle = fsolve(residual, [exact_radius - height / 2, exact_angle], xtol=1e-13)
    r_outer, _, _ = profile(r_inner, angle)
    r_mid = 0.5 * (r_inner + r_outer)
    # Tip of each arc (clamp at the origin, tangent x, curling towards +z about (0, radius)).
    tip = np.array([r_mid * math.sin(angle), r_mid * (1 - math.cos(angle))])
    tip_exact = np.array([exact_radius * math.sin(exact_angle),
                          exact_radius * (1 - math.cos(exact_angle))])
    return {
        "load_fraction": fraction,
        "radial_strain": radial,
        "angle_error": angle / exact_angle - 1,
        "thickness": r_outer - r_inner,
        "radius_error": r_mid / exact_radius - 1,
        "tip_error_over_L": float(np.linalg.norm(tip - tip_exact) / length),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fraction", type=float, nargs="*", default=[0.25, 0.5, 1.0])
    parser.add_argument("--no-radial", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = [bend(f, not args.no_radial) for f in args.fraction]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print("%9s %12s %10s %13s %12s" % ("M/(2piEI/L)", "angle err", "thickness", "radius err",
                                       "tip err / L"))
    for r in rows:
        print("%9.3f %+11.4f%% %10.5f %+12.4f%% %11.4f%%" % (
            r["load_fraction"], 100 * r["angle_error"], r["thickness"], 100 * r["radius_error"],
            100 * r["tip_error_over_L"]))


if __name__ == "__main__":
    main()
