#pragma once
// Symmetric sparsity patterns and random SPD matrices on them, for the LinearBackend tests
// (tests/linalg/backends.test.cpp, the in-process backends; tests/mumps, MUMPS under MPI).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "coneflow/core/types.hpp"

namespace coneflow {
namespace test {

/// A symmetric pattern (pairs i > j; the diagonal is implied) and a name for messages.
struct Pattern {
  std::string name;
  Index n = 0;
  std::vector<std::pair<Index, Index>> pairs;
};

/// Strictly diagonally dominant SPD matrix (lower triangle) on a pattern: off-diagonals uniform in
/// [-1, 1], diagonal = sum |row| + U(0.5, 1.5). Its condition number is small (< 1e3 here), so
/// backward-stable solves reach ~1e-13.
inline SparseMatrix dominant_lower(const Pattern& p, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> off(-1.0, 1.0), extra(0.5, 1.5);
  std::vector<double> diag(static_cast<std::size_t>(p.n), 0.0);
  std::vector<Triplet> t;
  for (auto [i, j] : p.pairs) {
    const double v = off(rng);
    t.emplace_back(i, j, v);
    diag[static_cast<std::size_t>(i)] += std::abs(v);
    diag[static_cast<std::size_t>(j)] += std::abs(v);
  }
  for (Index i = 0; i < p.n; ++i) t.emplace_back(i, i, diag[static_cast<std::size_t>(i)] + extra(rng));
  SparseMatrix a(p.n, p.n);
  a.setFromTriplets(t.begin(), t.end());
  return a;
}

inline Pattern diagonal_pattern(Index n) { return {"diagonal", n, {}}; }

inline Pattern tridiagonal_pattern(Index n) {
  Pattern p{"tridiagonal", n, {}};
  for (Index i = 1; i < n; ++i) p.pairs.emplace_back(i, i - 1);
  return p;
}

inline Pattern dense_pattern(Index n) {
  Pattern p{"dense", n, {}};
  for (Index j = 0; j < n; ++j)
    for (Index i = j + 1; i < n; ++i) p.pairs.emplace_back(i, j);
  return p;
}

/// Each pair (i > j) present with probability `density`.
inline Pattern random_pattern(Index n, double density, unsigned seed) {
  Pattern p{"random sparse", n, {}};
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (Index j = 0; j < n; ++j)
    for (Index i = j + 1; i < n; ++i)
      if (u(rng) < density) p.pairs.emplace_back(i, j);
  return p;
}

/// 3 dofs per node on an m^3 grid of nodes, each node coupled to its 26 neighbours (the pattern
/// of trilinear hexahedral stiffness). `shuffle`: the node numbering permuted by `seed`, so no
/// ordering gets it for free; otherwise lexicographic (x fastest).
inline Pattern grid3_pattern(Index m, unsigned seed, bool shuffle = true) {
  const Index nodes = m * m * m;
  std::vector<Index> label(static_cast<std::size_t>(nodes));
  for (Index i = 0; i < nodes; ++i) label[static_cast<std::size_t>(i)] = i;
  if (shuffle) {
    std::mt19937 rng(seed);
    std::shuffle(label.begin(), label.end(), rng);
  }
  auto id = [&](Index x, Index y, Index z) { return label[static_cast<std::size_t>((z * m + y) * m + x)]; };
  Pattern p{"3D grid, 3 dofs per node", 3 * nodes, {}};
  for (Index z = 0; z < m; ++z)
    for (Index y = 0; y < m; ++y)
      for (Index x = 0; x < m; ++x)
        for (Index dz = -1; dz <= 1; ++dz)
          for (Index dy = -1; dy <= 1; ++dy)
            for (Index dx = -1; dx <= 1; ++dx) {
              const Index X = x + dx, Y = y + dy, Z = z + dz;
              if (X < 0 || Y < 0 || Z < 0 || X >= m || Y >= m || Z >= m) continue;
              const Index a = id(x, y, z), b = id(X, Y, Z);
              if (b > a) continue;
              for (Index da = 0; da < 3; ++da)
                for (Index db = 0; db < 3; ++db) {
                  const Index i = 3 * a + da, j = 3 * b + db;
                  if (i > j) p.pairs.emplace_back(i, j);
                }
            }
  return p;
}

/// Entries uniform in [-1, 1].
inline Vector random_vector(Index n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vector v(n);
  for (Index i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

}  // namespace test
}  // namespace coneflow
