#include "core/mapping/mapping_solver.h"

#include <Eigen/Eigenvalues>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>

#include "core/mapping/global_perspective.h"

namespace flexi {

namespace {
double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Status validateWeightOptions(const MlsWeightOptions& w) {
  if (!(w.alpha > 0) || !std::isfinite(w.alpha))
    return invalidArgument("alpha must be a positive number, got " + std::to_string(w.alpha));
  if (!(w.beta > 0) || !std::isfinite(w.beta))
    return invalidArgument("beta must be a positive number, got " + std::to_string(w.beta));
  return Status::ok();
}
}  // namespace

Expected<MappingSolver> MappingSolver::create(const Mesh& mesh, const MappingOptions& options) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  return create(mesh, options, computeTopology(mesh));
}

Expected<MappingSolver> MappingSolver::create(const Mesh& mesh, const MappingOptions& options,
                                              std::shared_ptr<const MeshTopology> topology) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  FLEXI_RETURN_IF_ERROR(validateWeightOptions(options.weights));
  if (!topology || topology->welded.to_welded.size() != static_cast<size_t>(mesh.numVertices()))
    return invalidArgument("the topology is not this mesh's");
  MappingSolver s;
  s.options_ = options;
  s.faces_ = mesh.faces;
  const WeldedMesh& welded = topology->welded;
  FLEXI_ASSIGN_OR_RETURN(HeatDistanceSolver heat,
                         HeatDistanceSolver::create(welded.positions, welded.faces, options.geodesic));
  s.heat_ = std::make_shared<HeatDistanceSolver>(std::move(heat));
  s.topology_ = std::move(topology);
  s.distances_ = std::make_unique<ConstraintDistances>(*s.heat_);
  s.points_.resize(0, 3);
  s.q_.resize(0, 2);
  return s;
}

MappingSolver MappingSolver::fork() const {
  MappingSolver s;
  s.options_ = options_;
  s.faces_ = faces_;
  s.topology_ = topology_;
  s.heat_ = heat_;
  s.distances_ = std::make_unique<ConstraintDistances>(*s.heat_);
  s.points_.resize(0, 3);
  s.q_.resize(0, 2);
  return s;
}

Status MappingSolver::checkIndex(int i) const {
  if (i < 0 || i >= numConstraints())
    return invalidArgument("constraint " + std::to_string(i) + " does not exist (there are " +
                           std::to_string(numConstraints()) + ")");
  return Status::ok();
}

Status MappingSolver::validatePoint(const SurfacePoint& p, const std::string& where) const {
  if (p.isVertex()) {
    if (p.vertex >= static_cast<int32_t>(topology_->welded.to_welded.size()))
      return invalidArgument(where + ".vertex: vertex " + std::to_string(p.vertex) + " does not exist (the mesh has " +
                             std::to_string(topology_->welded.to_welded.size()) + " vertices)");
    return Status::ok();
  }
  if (p.face < 0 || p.face >= faces_.rows())
    return invalidArgument(where + ".face: face " + std::to_string(p.face) + " does not exist (the mesh has " +
                           std::to_string(faces_.rows()) + " triangles)");
  const Status s = heat_->validate(p);
  if (!s.isOk()) return invalidArgument(where + ": " + s.message());
  return Status::ok();
}

Eigen::Vector3d MappingSolver::position(const SurfacePoint& p) const {
  const SurfacePoint w = topology_->welded.toWelded(p);
  if (w.isVertex()) return topology_->welded.positions.row(w.vertex).transpose();
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) x += w.bary[k] * topology_->welded.positions.row(topology_->welded.faces(w.face, k)).transpose();
  return x;
}

Status MappingSolver::setConstraints(const std::vector<Constraint>& constraints) {
  std::vector<SurfacePoint> sources;
  sources.reserve(constraints.size());
  for (size_t i = 0; i < constraints.size(); ++i) {
    const std::string where = "constraints[" + std::to_string(i) + "]";
    FLEXI_RETURN_IF_ERROR(validatePoint(constraints[i].mesh, where + ".mesh"));
    if (!constraints[i].image.allFinite()) return invalidArgument(where + ".image: expected finite numbers");
    sources.push_back(topology_->welded.toWelded(constraints[i].mesh));
  }
  FLEXI_RETURN_IF_ERROR(distances_->setSources(sources));
  constraints_ = constraints;
  const auto n = static_cast<Eigen::Index>(constraints.size());
  points_.resize(n, 3);
  q_.resize(n, 2);
  for (Eigen::Index i = 0; i < n; ++i) {
    points_.row(i) = position(constraints[i].mesh).transpose();
    q_.row(i) = constraints[i].image.transpose();
  }
  weights_valid_ = false;
  return Status::ok();
}

Status MappingSolver::moveImagePoint(int i, const Eigen::Vector2d& image) {
  FLEXI_RETURN_IF_ERROR(checkIndex(i));
  if (!image.allFinite())
    return invalidArgument("constraints[" + std::to_string(i) + "].image: expected finite numbers");
  constraints_[i].image = image;
  q_.row(i) = image.transpose();
  return Status::ok();
}

Status MappingSolver::moveMeshPoint(int i, const SurfacePoint& p) {
  FLEXI_RETURN_IF_ERROR(checkIndex(i));
  FLEXI_RETURN_IF_ERROR(validatePoint(p, "constraints[" + std::to_string(i) + "].mesh"));
  FLEXI_RETURN_IF_ERROR(distances_->moveSource(i, topology_->welded.toWelded(p)));
  constraints_[i].mesh = p;
  points_.row(i) = position(p).transpose();
  weights_valid_ = false;
  return Status::ok();
}

Status MappingSolver::addConstraint(const Constraint& c) {
  const std::string where = "constraints[" + std::to_string(numConstraints()) + "]";
  FLEXI_RETURN_IF_ERROR(validatePoint(c.mesh, where + ".mesh"));
  if (!c.image.allFinite()) return invalidArgument(where + ".image: expected finite numbers");
  FLEXI_RETURN_IF_ERROR(distances_->addSource(topology_->welded.toWelded(c.mesh)));
  constraints_.push_back(c);
  const Eigen::Index n = numConstraints();
  points_.conservativeResize(n, 3);
  q_.conservativeResize(n, 2);
  points_.row(n - 1) = position(c.mesh).transpose();
  q_.row(n - 1) = c.image.transpose();
  weights_valid_ = false;
  return Status::ok();
}

Status MappingSolver::removeConstraint(int i) {
  FLEXI_RETURN_IF_ERROR(checkIndex(i));
  FLEXI_RETURN_IF_ERROR(distances_->removeSource(i));
  constraints_.erase(constraints_.begin() + i);
  const Eigen::Index n = numConstraints();
  for (Eigen::Index k = i; k < n; ++k) {
    points_.row(k) = points_.row(k + 1);
    q_.row(k) = q_.row(k + 1);
  }
  points_.conservativeResize(n, 3);
  q_.conservativeResize(n, 2);
  weights_valid_ = false;
  return Status::ok();
}

Status MappingSolver::setWeightOptions(const MlsWeightOptions& weights) {
  FLEXI_RETURN_IF_ERROR(validateWeightOptions(weights));
  options_.weights = weights;
  weights_valid_ = false;
  return Status::ok();
}

const Eigen::MatrixXd& MappingSolver::distanceColumns() const { return distances_->columns(); }

void MappingSolver::refreshWeights() {
  if (weights_valid_) return;
  const Eigen::MatrixXd& D = distances_->columns();
  mlsWeights(D, options_.weights, &weights_, &distance_sum_, &unreachable_);
  // The distances between the constraint points themselves, for leave-one-out: column j at p_i.
  const auto n = static_cast<Eigen::Index>(constraints_.size());
  Eigen::MatrixXd between(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const SurfacePoint w = topology_->welded.toWelded(constraints_[i].mesh);
    for (Eigen::Index j = 0; j < n; ++j) {
      if (w.isVertex()) {
        between(i, j) = D(w.vertex, j);
      } else {
        between(i, j) = 0;
        for (int k = 0; k < 3; ++k) between(i, j) += w.bary[k] * D(topology_->welded.faces(w.face, k), j);
      }
    }
  }
  loo_weights_ = leaveOneOutWeights(between, options_.weights);
  weights_valid_ = true;
  affine_.invalidate();
  residual_.invalidate();
}

void MappingSolver::prepareImageMoves() {
  if (!weights_valid_) return;
  const Positions& V = topology_->welded.positions;
  for (CachedAffine* c : {&affine_, &residual_})
    if (c->valid && !c->cached) {
      c->solver.rebuild(V, points_, weights_);
      c->cached = true;
    }
}

bool MappingSolver::imageMovesPrepared() const {
  bool any = false;
  for (const CachedAffine* c : {&affine_, &residual_}) {
    if (c->valid && !c->cached) return false;
    any = any || c->valid;
  }
  return weights_valid_ && any;
}

void MappingSolver::CachedAffine::update(const Positions& V, const ConstraintPoints& points,
                                         const WeightMatrix& weights, const ImagePoints& image) {
  if (!valid) {
    solveMlsAffine(V, points, weights, image, &moments, &T, &cams);
    q = image;
    valid = true;
    return;
  }
  if (q == image) return;
  if (!cached) {
    solver.rebuild(V, points, weights);
    cached = true;
  }
  for (Eigen::Index i = 0; i < image.rows(); ++i)
    if (image.row(i) != q.row(i)) {
      solver.applyImageDelta(static_cast<int>(i), (image.row(i) - q.row(i)).transpose(), &T, &cams);
      q.row(i) = image.row(i);
    }
}

LeaveOneOutErrors MappingSolver::leaveOneOut(MappingMode mode) const {
  switch (mode) {
    case MappingMode::kAffine:
      return leaveOneOutAffine(points_, q_, loo_weights_);
    case MappingMode::kSimilarity:
      return leaveOneOutSimilarity(points_, q_, loo_weights_, options_.similarity);
    case MappingMode::kPerspective:
      return leaveOneOutPerspective(points_, q_, loo_weights_);
    case MappingMode::kGlobalAffine:
      return leaveOneOutGlobalAffine(points_, q_);
    case MappingMode::kGlobalPerspective:
      return leaveOneOutGlobalPerspective(points_, q_);
    case MappingMode::kAuto:
      break;
  }
  return {};
}

std::optional<ProjectionMatrix> MappingSolver::perspectiveCamera(std::string* why, const LeaveOneOutErrors& affine_loo,
                                                                 const LeaveOneOutErrors& perspective_loo) const {
  if (numConstraints() < 6) {
    *why = "fewer than 6 constraints (" + std::to_string(numConstraints()) + "): no pinhole camera";
    return std::nullopt;
  }
  Expected<ProjectionMatrix> P = estimateProjectionDlt(points_, q_);
  if (!P) {
    *why = "no pinhole camera: " + P.status().message();
    return std::nullopt;
  }
  // From 7 constraints the camera can be cross-validated: it must predict the left-out points at
  // least as well as the local affine cameras alone, or it only adds noise.
  if (numConstraints() >= 7) {
    if (!perspective_loo.valid) {
      *why = "cross-validation: a camera cannot be fitted without some constraint (coplanar subsets)";
      return std::nullopt;
    }
    // Both the typical fold (median) and the worst ones (RMS, dominated by the folds that
    // extrapolate beyond the others) must not get worse: a camera that explains a taper or a bend
    // as perspective wins some folds and loses between them.
    if (perspective_loo.median > affine_loo.median || perspective_loo.rms > affine_loo.rms) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "cross-validation: leave-one-out error (median / RMS) %.3g / %.3g px with the camera, %.3g / %.3g "
                    "px without",
                    perspective_loo.median, perspective_loo.rms, affine_loo.median, affine_loo.rms);
      *why = buf;
      return std::nullopt;
    }
  }
  return *P;
}

Status MappingSolver::solveInto(MappingMode mode, MappingMode requested, MappingStats* stats, const ImagePoints** T,
                                const std::vector<LocalCamera>** cams) {
  const Positions& V = topology_->welded.positions;
  *T = &T_;
  *cams = &cams_;
  switch (mode) {
    case MappingMode::kAffine:
      affine_.update(V, points_, weights_, q_);
      *T = &affine_.T;
      *cams = &affine_.cams;
      break;
    case MappingMode::kPerspective: {
      const LeaveOneOutErrors affine_loo = leaveOneOutAffine(points_, q_, loo_weights_);
      const LeaveOneOutErrors perspective_loo = leaveOneOutPerspective(points_, q_, loo_weights_);
      std::string why;
      const std::optional<ProjectionMatrix> P = perspectiveCamera(&why, affine_loo, perspective_loo);
      if (requested == MappingMode::kPerspective) {
        stats->leave_one_out_rms = {{MappingMode::kAffine, affine_loo.rms},
                                    {MappingMode::kPerspective, perspective_loo.rms}};
      }
      stats->perspective_fallback = why;
      if (!P) {  // the affine base alone: exactly the affine mapping
        affine_.update(V, points_, weights_, q_);
        *T = &affine_.T;
        *cams = &affine_.cams;
        stats->mode_used = MappingMode::kAffine;
        stats->constraint_residuals.assign(affine_loo.errors.data(), affine_loo.errors.data() + affine_loo.errors.size());
        return Status::ok();
      }
      residual_.update(V, points_, weights_, projectionResiduals(*P, points_, q_));
      T_.resize(V.rows(), 2);
      cams_.resize(static_cast<size_t>(V.rows()));
      for (Eigen::Index v = 0; v < V.rows(); ++v) {
        LocalCamera jacobian;
        const Eigen::Vector3d x = V.row(v).transpose();
        const Eigen::Vector2d t = projectPoint(*P, x, &jacobian) + residual_.T.row(v).transpose();
        T_.row(v) = t.transpose();
        LocalCamera& cam = cams_[static_cast<size_t>(v)];
        cam.M = jacobian.M + residual_.cams[static_cast<size_t>(v)].M;
        cam.c = t - cam.M * x;
      }
      stats->mode_used = MappingMode::kPerspective;
      stats->constraint_residuals.assign(perspective_loo.errors.data(),
                                         perspective_loo.errors.data() + perspective_loo.errors.size());
      return Status::ok();
    }
    case MappingMode::kSimilarity:
      similarity_.solve(V, points_, weights_, q_, topology_->adjacency, heat_->components(), distance_sum_, options_.similarity,
                        &T_, &cams_, stats);
      stats->seed_vertex =
          similarity_.seed() == kNoWeldedVertex ? kNoInputVertex : topology_->welded.firstInputOf(similarity_.seed());
      break;
    case MappingMode::kGlobalAffine: {
      LocalCamera cam;
      const Eigen::VectorXd ones = Eigen::VectorXd::Ones(numConstraints());
      weightedAffineCamera(points_, q_, ones.data(), &cam.M, &cam.c);
      T_.resize(V.rows(), 2);
      for (Eigen::Index v = 0; v < V.rows(); ++v) T_.row(v) = cam.apply(V.row(v).transpose()).transpose();
      cams_.assign(static_cast<size_t>(V.rows()), cam);  // same size: no reallocation
      break;
    }
    case MappingMode::kGlobalPerspective: {
      FLEXI_ASSIGN_OR_RETURN(const ProjectionMatrix P, estimateProjectionDlt(points_, q_));
      T_.resize(V.rows(), 2);
      cams_.resize(static_cast<size_t>(V.rows()));
      for (Eigen::Index v = 0; v < V.rows(); ++v)
        T_.row(v) = projectPoint(P, V.row(v).transpose(), &cams_[v]).transpose();
      break;
    }
    case MappingMode::kAuto:
      FLEXI_ASSERT(false, "auto is resolved by solve()");
  }
  stats->mode_used = mode;
  const LeaveOneOutErrors loo = leaveOneOut(mode);
  stats->constraint_residuals.assign(loo.errors.data(), loo.errors.data() + loo.errors.size());
  if (requested == mode) stats->leave_one_out_rms = {{mode, loo.rms}};
  return Status::ok();
}

Status MappingSolver::checkSolvable(MappingMode mode) const {
  const int n = numConstraints();
  if (n < minimumConstraints(mode))
    return failedPrecondition(std::string(toString(mode)) + " mapping needs at least " +
                              std::to_string(minimumConstraints(mode)) + " constraints, got " + std::to_string(n));
  // Coincident or collinear mesh points leave the camera undetermined in two directions.
  const Eigen::RowVector3d c = points_.colwise().mean();
  const Eigen::Matrix3d S = (points_.rowwise() - c).transpose() * (points_.rowwise() - c);
  const Eigen::Vector3d lambda =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S, Eigen::EigenvaluesOnly).eigenvalues();
  if (!(lambda[1] > 1e-12 * lambda[2]))
    return failedPrecondition("the constraints' mesh points are " +
                              std::string(lambda[2] > 0 ? "collinear" : "all at one point") +
                              ": at least 3 points not on one line are needed");
  return Status::ok();
}

void MappingSolver::expand(MappingMode mode, const ImagePoints& T, const std::vector<LocalCamera>& cams) {
  const auto& to_welded = topology_->welded.to_welded;
  const auto nv = static_cast<Eigen::Index>(to_welded.size());
  mapping_.mode = mode;
  mapping_.image.resize(nv, 2);
  mapping_.cameras.resize(static_cast<size_t>(nv));
  mapping_.distance_sum.resize(nv);
  int unreachable = 0;
  for (Eigen::Index v = 0; v < nv; ++v) {
    const int32_t w = index(to_welded[v]);
    mapping_.image.row(v) = T.row(w);
    mapping_.cameras[v] = cams[w];
    mapping_.distance_sum[v] = distance_sum_[w];
    if (!std::isfinite(distance_sum_[w])) ++unreachable;
  }
  MappingStats& st = mapping_.stats;
  st.num_constraints = numConstraints();
  st.unreachable_vertices = unreachable;
  double worst = 0, sq = 0;
  for (int i = 0; i < numConstraints(); ++i) {
    const double e = (mapping_.mapPoint(faces_, constraints_[i].mesh) - constraints_[i].image).norm();
    worst = std::max(worst, e);
    sq += e * e;
  }
  st.constraint_error_max = worst;
  st.constraint_error_rms = numConstraints() ? std::sqrt(sq / numConstraints()) : 0.0;
}

Expected<const Mapping*> MappingSolver::solve(MappingMode mode) {
  FLEXI_RETURN_IF_ERROR(checkSolvable(mode));
  const auto t0 = std::chrono::steady_clock::now();
  refreshWeights();
  MappingStats stats;
  MappingMode solved = mode;
  if (mode == MappingMode::kAuto) {
    // Every candidate's leave-one-out error; the least wins (ties: the simpler, listed first).
    double best = std::numeric_limits<double>::infinity();
    solved = MappingMode::kAffine;
    for (MappingMode candidate : {MappingMode::kAffine, MappingMode::kPerspective, MappingMode::kSimilarity}) {
      LeaveOneOutErrors loo = leaveOneOut(candidate);
      if (candidate == MappingMode::kPerspective) {
        // A candidate only where its camera would be used: else it is affine again.
        std::string why;
        if (!perspectiveCamera(&why, leaveOneOut(MappingMode::kAffine), loo))
          loo.rms = loo.median = std::numeric_limits<double>::infinity();
      }
      stats.leave_one_out_rms.emplace_back(candidate, loo.rms);
      // The typical fold decides: the RMS is dominated by the few folds that extrapolate.
      if (loo.median < best) {
        best = loo.median;
        solved = candidate;
      }
    }
  }
  const ImagePoints* T = nullptr;
  const std::vector<LocalCamera>* cams = nullptr;
  FLEXI_RETURN_IF_ERROR(solveInto(solved, mode, &stats, &T, &cams));
  mapping_.stats = std::move(stats);
  expand(mode, *T, *cams);
  mapping_.stats.seconds = secondsSince(t0);
  return &mapping_;
}

Expected<Mapping> computeMapping(const Mesh& mesh, const std::vector<Constraint>& constraints, MappingMode mode,
                                 const MappingOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(MappingSolver solver, MappingSolver::create(mesh, options));
  FLEXI_RETURN_IF_ERROR(solver.setConstraints(constraints));
  FLEXI_ASSIGN_OR_RETURN(const Mapping* m, solver.solve(mode));
  return *m;
}

}  // namespace flexi
