#pragma once
// The result of mapping recovery: where every vertex lands in the source image, and the local
// weak-perspective camera T^(v)(p) = M^(v) p + c^(v) that put it there (paper Eq. 3).

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

#include "core/mapping/constraint.h"
#include "core/mesh/mesh.h"
#include "core/mesh/weld.h"

namespace flexi {

using ImagePoints = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;  // #points by 2, pixels

/// T(p) = M p + c, p in mesh coordinates, T(p) in pixels.
struct LocalCamera {
  Eigen::Matrix<double, 2, 3> M = Eigen::Matrix<double, 2, 3>::Zero();
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  Eigen::Vector2d apply(const Eigen::Vector3d& p) const { return M * p + c; }
};

struct MappingStats {
  int num_constraints = 0;
  InputVertex seed_vertex = kNoInputVertex;  // similarity (MappingSolver): BFS seed of the largest component
  long long iterations_total = 0;   // similarity: Gauss-Newton iterations over all vertices
  int iterations_max = 0;           // similarity: the most any vertex needed
  double iterations_mean = 0.0;     // similarity: iterations_total / vertices solved
  int not_converged = 0;            // similarity: vertices that hit max_iterations
  int unreachable_vertices = 0;     // input vertices no constraint reaches (own component)
  double constraint_error_max = 0;  // max over i of |T(p_i) - q_i|, pixels
  double constraint_error_rms = 0;  // RMS over i of |T(p_i) - q_i|, pixels
  double seconds = 0;               // wall time of the mapping step (distances excluded)

  // Which local cameras produced T: the requested mode, auto's choice, or affine where perspective
  // fell back to its affine base.
  MappingMode mode_used = MappingMode::kAffine;
  // perspective (and auto's perspective candidate): why the pinhole camera was not used ("fewer
  // than 6 constraints", "coplanar ...", "cross-validation: ..."); empty when it was.
  std::string perspective_fallback;
  // Leave-one-out RMS error (pixels) of each mode evaluated (core/mapping/leave_one_out.h):
  // auto's candidates, or the mode solved; +inf for a mode that cannot be determined.
  std::vector<std::pair<MappingMode, double>> leave_one_out_rms;
  // n, input order: each constraint's leave-one-out error in mode_used, pixels (its q_i predicted
  // from the others); NaN where it cannot be predicted. A mis-clicked pair stands out here.
  std::vector<double> constraint_residuals;
};

struct Mapping {
  MappingMode mode = MappingMode::kAffine;
  ImagePoints image;                 // #V by 2: T(v) for every input vertex, input order
  std::vector<LocalCamera> cameras;  // #V local cameras (for global modes: the Jacobian at v)
  Eigen::VectorXd distance_sum;      // #V: F(v) = Σ_i D(v, p_i) (normalized); +inf where no constraint reaches
  MappingStats stats;

  /// T at a surface point: the vertex's T, or the barycentric interpolation of its face's
  /// vertex mappings (paper §3). `faces` is the mesh's face table.
  Eigen::Vector2d mapPoint(const Triangles& faces, const SurfacePoint& p) const;
};

}  // namespace flexi
