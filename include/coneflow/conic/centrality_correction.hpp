// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Gondzio's centrality correction on a product of symmetric cones: the complementarity target
/// that moves the eigenvalues of a trial point's Jordan product back into a band around mu.

#include <algorithm>
#include <cmath>
#include <type_traits>

#include "coneflow/conic/cone_product.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// The correction of one eigenvalue l of a complementarity product into [lo, hi]: lo - l below
/// the band, hi - l above it but not below -hi (a product far above the band is not pulled all
/// the way down: a large product is harmless, a small one blocks the step), 0 inside.
inline double centrality_clip(double l, double lo, double hi) {
  if (l < lo) return lo - l;
  if (l > hi) return std::max(hi - l, -hi);
  return 0.0;
}

/// t = the centrality correction of the cone-wise Jordan product u (size cones.rows()), band
/// [lo, hi]: on a nonnegative cone entry-wise centrality_clip; on a second-order cone u = l1 c1 +
/// l2 c2 in its spectral frame (l = u0 -+ |u1|, c = (1, -+u1/|u1|)/2), t = clip(l1) c1 +
/// clip(l2) c2. Zero-cone rows and positive semidefinite cones get t = 0 (no correction: the PSD
/// case would need an eigendecomposition per cone, and the solver only uses the correction as an
/// optional extra direction, so leaving a cone uncorrected is safe). Returns max |t_i|.
inline double centrality_correction(const ConeProduct& cones, const Vector& u, double lo,
                                    double hi, Vector& t) {
  t.setZero(cones.rows());
  double worst = 0;
  cones.for_each([&](const auto& c) {
    using C = std::decay_t<decltype(c)>;
    const double* uc = u.data() + c.offset;
    double* tc = t.data() + c.offset;
    if constexpr (std::is_same_v<C, NonnegativeCone>) {
      for (Index i = 0; i < c.dim; ++i) {
        tc[i] = centrality_clip(uc[i], lo, hi);
        worst = std::max(worst, std::abs(tc[i]));
      }
    } else if constexpr (std::is_same_v<C, SecondOrderCone>) {
      double n1 = 0;
      for (Index i = 1; i < c.dim; ++i) n1 += uc[i] * uc[i];
      n1 = std::sqrt(n1);
      const double c1 = centrality_clip(uc[0] - n1, lo, hi);
      const double c2 = centrality_clip(uc[0] + n1, lo, hi);
      tc[0] = 0.5 * (c1 + c2);
      worst = std::max(worst, std::abs(tc[0]));
      if (n1 > 0) {
        const double f = 0.5 * (c2 - c1) / n1;
        for (Index i = 1; i < c.dim; ++i) {
          tc[i] = f * uc[i];
          worst = std::max(worst, std::abs(tc[i]));
        }
      }
    }
  });
  return worst;
}

}  // namespace detail
}  // namespace coneflow
