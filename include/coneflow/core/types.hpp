// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Scalar, index and sparse-matrix types shared by every layer.

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace coneflow {

/// Index type for rows, columns and counts (signed, as Eigen's sparse storage index).
using Index = int;
/// Floating-point type of all numerics.
using Scalar = double;
/// Dense dynamic vector.
using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
/// Dense dynamic matrix (column-major).
using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
/// Compressed sparse column matrix, the storage of every sparse operator in coneflow.
using SparseMatrix = Eigen::SparseMatrix<Scalar, Eigen::ColMajor, Index>;
/// (row, column, value) triplet for assembling a SparseMatrix.
using Triplet = Eigen::Triplet<Scalar, Index>;

}  // namespace coneflow
