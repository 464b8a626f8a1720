#!/usr/bin/python3
"""Factor of safety of a plane slope by Bishop's simplified method of slices (circular slip
surfaces, moment equilibrium of the sliding mass about the circle's centre, interslice shear
forces neglected), minimised over circles. An independent check of examples/slope --geometry
plane: it shares no code with coneflow, only the geometry.

Geometry (as mesh/slope.hpp): toe at (0, 0), crest at (g H, H); the ground is z = 0 in front of
the toe (x < 0) and z = H behind the crest; a firm base at z = -D that circles may not cross.
Soil: unit weight gamma = rho * 9.81 [N/m^3], cohesion c [Pa], friction angle phi [deg], dry.

Bishop:  F = sum[(c b + W tan phi) / m] / sum[W sin a],  m = cos a + sin a tan phi / F,
a the base inclination of a slice (positive where the base rises away from the toe), iterated to
a fixed point in F. The search: a grid over the circle's centre (x_c, z_c) and its lowest point
depth, then a pattern search (Hooke-Jeeves) from the best few grid circles.

  tools/limit_equilibrium.py --height 10 --gradient 2 --foundation-depth 10 \
      --cohesion 40e3 --phi 20 --density 2000 [--slices 400] [--json FILE]
"""
import argparse
import json
import math
import sys


def ground(x, H, g):
    if x <= 0:
        return 0.0
    if g == 0 or x >= g * H:
        return H
    return x / g


def bishop(xc, zc, R, p):
    """F of the circle (xc, zc, R), or None if it is not a valid slip circle."""
    H, g, D, c, tphi, gam, n = p['H'], p['g'], p['D'], p['c'], p['tphi'], p['gamma'], p['slices']
    if R <= 0 or zc - R < -D - 1e-9:
        return None
    # The circle's x range under the ground: scan its chord [xc - R, xc + R].
    x0, x1 = xc - R, xc + R
    b = (x1 - x0) / n
    slices = []
    for i in range(n):
        x = x0 + (i + 0.5) * b
        dz = math.sqrt(max(R * R - (x - xc) ** 2, 0.0))
        zb = zc - dz
        zg = ground(x, H, g)
        if zb < zg and dz > 0:
            sin_a = (x - xc) / R
            cos_a = dz / R
            slices.append((gam * (zg - zb) * b, sin_a, cos_a))
    if len(slices) < 5:
        return None
    # The mass must be contiguous and reach the slope face: its weight must drive the slide.
    drive = sum(W * s for W, s, _ in slices)
    if drive <= 0:
        return None
    F = 1.5
    for _ in range(200):
        resist = 0.0
        for W, s, co in slices:
            m = co + s * tphi / F
            if m < 0.2:  # the usual guard: a base steeper than this at the toe is not admissible
                return None
            resist += (c * b + W * tphi) / m  # b: the slice width
        Fn = resist / drive
        if abs(Fn - F) < 1e-10 * F:
            F = Fn
            break
        F = Fn
    return F


def circle_from(xc, zc, zlow):
    return xc, zc, zc - zlow


def search(p):
    H, g, D = p['H'], p['g'], p['D']
    run = g * H
    best = []
    xs = [-0.5 * H + i * (run + 1.5 * H) / 24 for i in range(25)]
    zs = [H * 0.5 + i * (2.5 * H) / 20 for i in range(21)]
    zl = [-D + i * (D + 0.5 * H) / 16 for i in range(17)]
    for xc in xs:
        for zc in zs:
            for z in zl:
                F = bishop(*circle_from(xc, zc, z), p)
                if F is not None:
                    best.append((F, xc, zc, z))
    best.sort()
    result = None
    for F0, xc, zc, z in best[:5]:
        pt = [xc, zc, z]
        F = F0
        step = [0.05 * H, 0.05 * H, 0.05 * H]
        while max(step) > 1e-4 * H:
            improved = False
            for k in range(3):
                for sgn in (1, -1):
                    q = list(pt)
                    q[k] += sgn * step[k]
                    if q[2] < -D:
                        q[2] = -D
                    Fq = bishop(*circle_from(*q), p)
                    if Fq is not None and Fq < F:
                        F, pt, improved = Fq, q, True
            if not improved:
                step = [s / 2 for s in step]
        if result is None or F < result[0]:
            result = (F, pt)
    return result


def main():
    a = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument('--height', type=float, default=10)
    a.add_argument('--gradient', type=float, default=2)
    a.add_argument('--foundation-depth', type=float, default=10)
    a.add_argument('--cohesion', type=float, default=40e3)
    a.add_argument('--phi', type=float, default=20)
    a.add_argument('--density', type=float, default=2000)
    a.add_argument('--slices', type=int, default=400)
    a.add_argument('--json')
    o = a.parse_args()
    if o.height <= 0 or o.gradient < 0 or o.foundation_depth <= 0 or o.cohesion < 0 or not 0 <= o.phi < 60:
        print('error: need height > 0, gradient >= 0, foundation depth > 0, c >= 0, 0 <= phi < 60',
              file=sys.stderr)
        return 2
    p = dict(H=o.height, g=o.gradient, D=o.foundation_depth, c=o.cohesion,
             tphi=math.tan(math.radians(o.phi)), gamma=o.density * 9.81, slices=o.slices)
    F, (xc, zc, zlow) = search(p)
    out = dict(method='Bishop simplified, circular surfaces, minimised over circles', fos=F,
               centre_x_m=xc, centre_z_m=zc, radius_m=zc - zlow, lowest_z_m=zlow,
               height_m=o.height, gradient=o.gradient, foundation_depth_m=o.foundation_depth,
               cohesion_pa=o.cohesion, phi_deg=o.phi, density_kg_m3=o.density)
    if o.json:
        with open(o.json, 'w') as f:
            json.dump(out, f, indent=2)
    print('Bishop simplified FOS = %.4f  (circle centre (%.3f, %.3f) m, radius %.3f m, lowest z %.3f m)'
          % (F, xc, zc, zc - zlow, zlow))
    return 0


if __name__ == '__main__':
    sys.exit(main())
