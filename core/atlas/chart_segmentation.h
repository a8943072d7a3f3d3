#pragma once
// Chart segmentation for the texture atlas (paper step 1): the faces of a position-welded mesh are
// split into charts that are each nearly developable, so that a conformal parametrization (LSCM,
// core/atlas/lscm.h) flattens each with little stretch. In the spirit of the D-Charts / Lévy et
// al. 2002 segmentations: charts grow over the chart graph (core/atlas/chart_adjacency.h) from
// seeds, a face joining the chart whose mean normal it deviates least from, and only while its
// normal stays within a cone around that mean; Lloyd iterations then move every seed to the
// centre of its chart and regrow all charts together. Faces no seed can reach start new charts.
// Finally charts merge, smallest first, into the neighbour they share most boundary with while
// the union's normals fit in a cone (a wider one for fragments much smaller than the neighbour).

#include <Eigen/Core>
#include <cstdint>

#include "core/atlas/chart_adjacency.h"
#include "core/atlas/progress.h"
#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct ChartSegmentationOptions {
  // Largest angle between a face normal and the area-weighted mean normal of its chart, in
  // degrees, in (0, 90). A sphere splits into caps of this angular radius; LSCM's area distortion
  // over such a cap grows like 1 / cos²(angle / 2) from its centre to its rim.
  double max_cone_angle_deg = 40.0;
  // Lloyd iterations (reseed every chart at its most interior face, regrow all charts at once),
  // >= 0. Each one costs about as much as the first growth.
  int relaxation_iterations = 3;
  // Weight of the boundary term in a face's growth cost, >= 0: the cost is the normal deviation
  // (1 - cos of the angle to the chart's mean normal) plus this weight times the fraction of the
  // face's perimeter that would become new chart boundary (from -1 to 1). Favours round charts.
  double compactness_weight = 0.1;
  // A chart whose area is at most this fraction of a neighbour's may merge into it as long as the
  // union's normals stay within small_chart_cone_deg (others only within max_cone_angle_deg),
  // in [0, 1]. Mops up the fragments growth leaves between charts on noisy surfaces.
  double small_chart_area_ratio = 0.1;
  // Cone limit for merging small charts, degrees, in [max_cone_angle_deg, 90).
  double small_chart_cone_deg = 70.0;
  // Progress of this stage, [0, 1]; return false to cancel.
  AtlasProgress progress;
};

struct ChartSegmentation {
  Eigen::VectorXi chart;   // #F chart id in [0, num_charts), -1 for degenerate faces
  int32_t num_charts = 0;  // every chart is non-empty and connected through adjacency links
};

/// Segments the non-degenerate faces of a welded mesh (`faces` #F by 3 into `positions` #V by 3,
/// `adjacency` built from them by buildChartAdjacency). Every linked path inside a chart crosses
/// only links; charts never span components, non-manifold or inconsistently oriented edges.
/// Errors: options out of range (kInvalidArgument), cancellation (atlasCancelled()).
/// O(F log F) per iteration.
Expected<ChartSegmentation> segmentCharts(const Positions& positions, const Triangles& faces,
                                          const ChartAdjacency& adjacency,
                                          const ChartSegmentationOptions& options = {});

}  // namespace flexi
