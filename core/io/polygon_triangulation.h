#pragma once
// Splitting one planar-ish polygon from a mesh file (OBJ, PLY, OFF faces with more than three
// corners) into triangles.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "core/common/status.h"

namespace flexi {

/// Triangulates the polygon whose corners, in order, are `corners` (n >= 3 points in 3D).
///
/// Appends n - 2 triangles to `triangles`, each a triple of corner numbers in [0, n) with the
/// polygon's orientation. A triangle is passed through unchanged (even with zero area). A convex
/// polygon becomes the fan (0, k, k+1) for k = 1 .. n-2. Any other polygon is projected onto the
/// plane through its Newell normal and ear-clipped.
///
/// Fails with kInvalidArgument (message says why, without a location; the caller adds it) when
/// n < 3, when all corners are collinear or coincide (zero Newell normal), or when the projected
/// polygon is self-intersecting or cannot be ear-clipped. Non-convex polygons cost O(n^2).
/// `triangles` is left unchanged on failure.
Status triangulatePolygon(std::span<const Eigen::Vector3d> corners, std::vector<std::array<int32_t, 3>>* triangles);

}  // namespace flexi
