#pragma once
// Baseline: one pinhole camera for the whole model by the normalized Direct Linear Transform
// (Hartley & Zisserman, Alg. 7.1), as the photogrammetric approach of paper §3 would recover it.

#include <Eigen/Core>

#include "core/common/status.h"
#include "core/mapping/mapping.h"
#include "core/mapping/mls_moments.h"

namespace flexi {

using ProjectionMatrix = Eigen::Matrix<double, 3, 4>;

/// P with q ~ P [p; 1] from n >= 6 correspondences, normalized so that the constraint points lie
/// in front of the camera (w > 0) and ‖P‖_F = 1. Errors: fewer than 6 points, or a degenerate
/// configuration (all mesh points on one plane or line: the DLT has no unique solution).
Expected<ProjectionMatrix> estimateProjectionDlt(const ConstraintPoints& points, const ImagePoints& image);

/// Projects p; where the depth w is within 1e-12 of zero it is clamped away from zero, so the
/// result is finite for every point. *camera (optional) is the Jacobian of the projection at p as
/// a local affine camera: M = dT/dp, c = T(p) - M p.
Eigen::Vector2d projectPoint(const ProjectionMatrix& P, const Eigen::Vector3d& p, LocalCamera* camera = nullptr);

}  // namespace flexi
