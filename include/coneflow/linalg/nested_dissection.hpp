// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Nested-dissection fill-reducing ordering: recursive bisection of the graph of A by vertex
/// separators taken from BFS level structures, with AMD on small subgraphs.

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <unordered_map>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/linalg/amd_ordering.hpp"

namespace coneflow {
namespace detail {

/// Undirected graph in CSR form (no self loops) with vertex weights.
struct NdGraph {
  std::vector<Index> xadj, adj, weight;
  Index size() const { return static_cast<Index>(xadj.size()) - 1; }
};

/// The graph of a symmetric matrix given by its lower triangle (entries above the diagonal are
/// taken as their mirror, so a full matrix works too).
inline NdGraph graph_of_lower(const SparseMatrix& lower) {
  const Index n = static_cast<Index>(lower.cols());
  std::vector<Index> degree(static_cast<std::size_t>(n) + 1, 0);
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator it(lower, j); it; ++it)
      if (it.row() != j) {
        ++degree[static_cast<std::size_t>(it.row())];
        ++degree[static_cast<std::size_t>(j)];
      }
  NdGraph g;
  g.xadj.assign(static_cast<std::size_t>(n) + 1, 0);
  for (Index i = 0; i < n; ++i) g.xadj[i + 1] = g.xadj[i] + degree[i];
  g.adj.resize(static_cast<std::size_t>(g.xadj[n]));
  std::vector<Index> fill(g.xadj.begin(), g.xadj.end() - 1);
  for (Index j = 0; j < n; ++j)
    for (SparseMatrix::InnerIterator it(lower, j); it; ++it)
      if (it.row() != j) {
        g.adj[fill[it.row()]++] = j;
        g.adj[fill[j]++] = static_cast<Index>(it.row());
      }
  // Sort and drop duplicates (a full matrix gives each edge twice per side).
  std::vector<Index> xadj(static_cast<std::size_t>(n) + 1, 0);
  Index out = 0;
  for (Index i = 0; i < n; ++i) {
    auto b = g.adj.begin() + g.xadj[i], e = g.adj.begin() + g.xadj[i + 1];
    std::sort(b, e);
    e = std::unique(b, e);
    for (auto it = b; it != e; ++it) g.adj[out++] = *it;
    xadj[i + 1] = out;
  }
  g.adj.resize(static_cast<std::size_t>(out));
  g.xadj = std::move(xadj);
  g.weight.assign(static_cast<std::size_t>(n), 1);
  return g;
}

/// Merges indistinguishable vertices (equal closed neighbourhoods, e.g. the 3 dofs of a node) into
/// one weighted vertex; `members` lists the original vertices of each compressed vertex.
inline NdGraph compress_graph(const NdGraph& g, std::vector<std::vector<Index>>& members) {
  const Index n = g.size();
  std::vector<std::uint64_t> hash(static_cast<std::size_t>(n));
  for (Index v = 0; v < n; ++v) {
    // Order-independent hash of the closed neighbourhood (equal sets give equal hashes).
    std::uint64_t s = static_cast<std::uint64_t>(v) * 0x9E3779B97F4A7C15ULL;
    for (Index k = g.xadj[v]; k < g.xadj[v + 1]; ++k)
      s += static_cast<std::uint64_t>(g.adj[k]) * 0x9E3779B97F4A7C15ULL;
    hash[v] = s ^ (static_cast<std::uint64_t>(g.xadj[v + 1] - g.xadj[v]) << 40);
  }
  auto same = [&](Index a, Index b) {
    if (g.xadj[a + 1] - g.xadj[a] != g.xadj[b + 1] - g.xadj[b]) return false;
    // closed neighbourhoods: N(a) + a == N(b) + b, both adjacency lists sorted
    std::vector<Index> na(g.adj.begin() + g.xadj[a], g.adj.begin() + g.xadj[a + 1]);
    std::vector<Index> nb(g.adj.begin() + g.xadj[b], g.adj.begin() + g.xadj[b + 1]);
    na.insert(std::upper_bound(na.begin(), na.end(), a), a);
    nb.insert(std::upper_bound(nb.begin(), nb.end(), b), b);
    return na == nb;
  };
  std::vector<Index> group(static_cast<std::size_t>(n), -1);
  std::unordered_map<std::uint64_t, std::vector<Index>> buckets;
  buckets.reserve(static_cast<std::size_t>(n));
  members.clear();
  for (Index v = 0; v < n; ++v) {
    auto& reps = buckets[hash[v]];
    for (Index r : reps)
      if (same(r, v)) {
        group[v] = group[r];
        break;
      }
    if (group[v] < 0) {
      group[v] = static_cast<Index>(members.size());
      members.emplace_back();
      reps.push_back(v);
    }
    members[static_cast<std::size_t>(group[v])].push_back(v);
  }
  const Index m = static_cast<Index>(members.size());
  NdGraph c;
  c.xadj.assign(static_cast<std::size_t>(m) + 1, 0);
  c.weight.resize(static_cast<std::size_t>(m));
  std::vector<Index> mark(static_cast<std::size_t>(m), -1);
  for (Index q = 0; q < m; ++q) {
    const Index v = members[q].front();
    c.weight[q] = static_cast<Index>(members[q].size());
    mark[q] = q;
    for (Index k = g.xadj[v]; k < g.xadj[v + 1]; ++k) {
      const Index t = group[g.adj[k]];
      if (mark[t] != q) {
        mark[t] = q;
        c.adj.push_back(t);
      }
    }
    c.xadj[q + 1] = static_cast<Index>(c.adj.size());
  }
  return c;
}

/// Recursive nested dissection on a weighted graph; appends vertices to `order` (elimination
/// order: part A, part B, separator).
class NestedDissector {
 public:
  NestedDissector(const NdGraph& g, Index leaf_size) : g_(g), leaf_size_(leaf_size) {
    const std::size_t n = static_cast<std::size_t>(g.size());
    local_.assign(n, -1);
    level_.assign(n, -1);
    mark_.assign(n, 0);
    seen_.assign(n, 0);
  }

  void run(std::vector<Index>& order) {
    std::vector<Index> all(static_cast<std::size_t>(g_.size()));
    std::iota(all.begin(), all.end(), 0);
    dissect(all, order);
  }

 private:
  // Vertices of `set` are "active" while mark_ == stamp_.
  void activate(const std::vector<Index>& set) {
    ++stamp_;
    for (Index v : set) mark_[v] = stamp_;
  }
  bool active(Index v) const { return mark_[v] == stamp_; }

  // BFS from `root` over active vertices; fills level_ and returns the levels.
  // level_ is -1 everywhere but on the vertices of the previous BFS (visited_), so a BFS costs
  // the size of its component, not of the set.
  std::vector<std::vector<Index>> bfs(Index root) {
    for (Index v : visited_) level_[v] = -1;
    visited_.clear();
    std::vector<std::vector<Index>> levels;
    levels.push_back({root});
    level_[root] = 0;
    while (true) {
      visited_.insert(visited_.end(), levels.back().begin(), levels.back().end());
      std::vector<Index> next;
      for (Index v : levels.back())
        for (Index k = g_.xadj[v]; k < g_.xadj[v + 1]; ++k) {
          const Index u = g_.adj[k];
          if (active(u) && level_[u] < 0) {
            level_[u] = static_cast<Index>(levels.size());
            next.push_back(u);
          }
        }
      if (next.empty()) break;
      levels.push_back(std::move(next));
    }
    return levels;
  }

  Index active_degree(Index v) const {
    Index d = 0;
    for (Index k = g_.xadj[v]; k < g_.xadj[v + 1]; ++k) d += active(g_.adj[k]) ? 1 : 0;
    return d;
  }

  void order_with_amd(const std::vector<Index>& set, std::vector<Index>& order) {
    const Index m = static_cast<Index>(set.size());
    if (m <= 3) {
      order.insert(order.end(), set.begin(), set.end());
      return;
    }
    for (Index i = 0; i < m; ++i) local_[set[i]] = i;
    std::vector<Triplet> t;
    for (Index i = 0; i < m; ++i) {
      const Index v = set[i];
      t.emplace_back(i, i, 1.0);
      for (Index k = g_.xadj[v]; k < g_.xadj[v + 1]; ++k) {
        const Index u = g_.adj[k];
        if (active(u) && local_[u] > i) t.emplace_back(local_[u], i, 1.0);
      }
    }
    SparseMatrix sub(m, m);
    sub.setFromTriplets(t.begin(), t.end());
    const std::vector<Index> p = AmdOrdering{}(sub);
    for (Index k = 0; k < m; ++k) order.push_back(set[p[k]]);
    for (Index v : set) local_[v] = -1;
  }

  void dissect(const std::vector<Index>& set, std::vector<Index>& order) {
    activate(set);
    if (static_cast<Index>(set.size()) <= leaf_size_) {
      order_with_amd(set, order);
      return;
    }
    // Connected components are ordered independently (no separator needed between them).
    std::vector<std::vector<Index>> levels = bfs(set.front());
    Index reached = 0;
    for (const auto& l : levels) reached += static_cast<Index>(l.size());
    if (reached < static_cast<Index>(set.size())) {
      ++seen_stamp_;
      std::vector<std::vector<Index>> parts;
      for (Index v : set) {
        if (seen_[v] == seen_stamp_) continue;
        std::vector<Index> c;
        for (const auto& l : bfs(v))
          for (Index u : l) {
            c.push_back(u);
            seen_[u] = seen_stamp_;
          }
        parts.push_back(std::move(c));
      }
      for (const auto& p : parts) dissect(p, order);
      return;
    }
    // Pseudo-peripheral root (George & Liu): restart from a minimum-degree vertex of the last
    // level while the eccentricity grows.
    for (int it = 0; it < 6; ++it) {
      Index best = levels.back().front(), best_degree = active_degree(best);
      for (Index v : levels.back()) {
        const Index d = active_degree(v);
        if (d < best_degree) best = v, best_degree = d;
      }
      auto trial = bfs(best);
      if (trial.size() <= levels.size()) {
        bfs(levels.front().front());  // restore level_ for the kept structure
        break;
      }
      levels = std::move(trial);
    }
    const Index h = static_cast<Index>(levels.size());
    if (h < 3) {  // (nearly) a clique: nothing to dissect
      order_with_amd(set, order);
      return;
    }
    // Candidate separator at level m: the vertices of level m with a neighbour in level m+1.
    // Pick the level minimising |S| / (|A| |B|) (weighted), a balance-aware cut measure.
    std::vector<Index> level_weight(static_cast<std::size_t>(h), 0), sep_weight(static_cast<std::size_t>(h), 0);
    Index total = 0;
    for (Index l = 0; l < h; ++l) {
      for (Index v : levels[l]) {
        level_weight[l] += g_.weight[v];
        bool touches_next = false;
        for (Index k = g_.xadj[v]; k < g_.xadj[v + 1] && !touches_next; ++k) {
          const Index u = g_.adj[k];
          touches_next = active(u) && level_[u] == l + 1;
        }
        if (touches_next) sep_weight[l] += g_.weight[v];
      }
      total += level_weight[l];
    }
    Index best_level = -1;
    double best_cost = 0.0;
    Index below = level_weight[0];
    for (Index l = 1; l + 1 < h; ++l) {
      const double wa = static_cast<double>(below + level_weight[l] - sep_weight[l]);
      const double wb = static_cast<double>(total - below - level_weight[l]);
      below += level_weight[l];
      if (wa <= 0 || wb <= 0) continue;
      const double cost = static_cast<double>(sep_weight[l]) / (wa * wb);
      if (best_level < 0 || cost < best_cost) best_level = l, best_cost = cost;
    }
    if (best_level < 0) {
      order_with_amd(set, order);
      return;
    }
    std::vector<Index> part_a, part_b, sep;
    for (Index l = 0; l < h; ++l)
      for (Index v : levels[l]) {
        if (l < best_level) {
          part_a.push_back(v);
        } else if (l > best_level) {
          part_b.push_back(v);
        } else {
          bool touches_next = false;
          for (Index k = g_.xadj[v]; k < g_.xadj[v + 1] && !touches_next; ++k) {
            const Index u = g_.adj[k];
            touches_next = active(u) && level_[u] == l + 1;
          }
          (touches_next ? sep : part_a).push_back(v);
        }
      }
    dissect(part_a, order);
    dissect(part_b, order);
    order.insert(order.end(), sep.begin(), sep.end());
  }

  const NdGraph& g_;
  Index leaf_size_;
  std::vector<Index> local_, level_, mark_, seen_, visited_;
  Index stamp_ = 0, seen_stamp_ = 0;
};

}  // namespace detail

/// Ordering policy: nested dissection of the graph of A. Indistinguishable vertices (the dofs of
/// one node) are merged first; each connected subgraph larger than `leaf_size` merged vertices is
/// split by a vertex separator taken from a BFS level structure rooted at a pseudo-peripheral
/// vertex (the level minimising |S|/(|A||B|), thinned to the vertices touching the next level);
/// A and B are ordered recursively, then S. Smaller subgraphs are ordered by AMD.
/// `operator()` takes the lower triangle (CSC, n x n) and returns perm with perm[new] = old.
struct NestedDissectionOrdering {
  static constexpr const char* name = "nested-dissection";  ///< the ordering in reports
  /// Subgraphs with at most this many (merged) vertices are ordered by AMD; >= 1.
  Index leaf_size = 200;

  /// The fill-reducing permutation of the n x n symmetric matrix whose lower triangle (CSC) is
  /// `lower`: perm (size n) with perm[new] = old. Throws Error if `lower` is not square or
  /// leaf_size < 1.
  std::vector<Index> operator()(const SparseMatrix& lower) const {
    if (lower.rows() != lower.cols())
      detail::throw_invalid("NestedDissectionOrdering matrix rows", lower.rows(),
                            detail::concat("equal to cols = ", lower.cols()));
    if (leaf_size < 1) detail::throw_invalid("NestedDissectionOrdering::leaf_size", leaf_size, ">= 1");
    const detail::NdGraph g = detail::graph_of_lower(lower);
    std::vector<std::vector<Index>> members;
    const detail::NdGraph c = detail::compress_graph(g, members);
    std::vector<Index> corder;
    corder.reserve(members.size());
    detail::NestedDissector(c, leaf_size).run(corder);
    std::vector<Index> perm;
    perm.reserve(static_cast<std::size_t>(g.size()));
    for (Index q : corder) perm.insert(perm.end(), members[q].begin(), members[q].end());
    return perm;
  }
};

}  // namespace coneflow
