#pragma once
// A synthetic "photographed object" with known ground truth, for tests, benchmarks and the demo:
// the model is a capped cylinder; the photographed object has the same topology but other
// proportions (tapered, wider, shorter, slightly bent), and is photographed by a pinhole camera
// with strong perspective. The true mapping of model vertex v is the projection of object vertex v,
// so every mode's reprojection error can be measured (paper Fig. 2/3 setting).

#include <vector>

#include "core/mapping/constraint.h"
#include "core/mapping/global_perspective.h"
#include "core/mapping/mapping.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct PhotoSceneOptions {
  int segments = 96;                   // around the axis
  int stacks = 48;                     // along the axis
  double model_radius = 1.0;           // model cylinder radius (mesh units)
  double model_height = 3.0;           // model cylinder height
  double object_radius_bottom = 1.35;  // photographed object: radius at its base
  double object_radius_top = 0.85;     // photographed object: radius at its top (taper)
  double object_height = 2.4;          // photographed object: height
  double object_bend = 0.25;           // photographed object: sideways bend of the axis at the top
  double camera_distance = 5.0;        // from the object's axis, in object units (strong perspective)
  double camera_elevation = 0.6;       // camera height above the object's mid-height
  double camera_azimuth = 0.0;         // camera turned about the object's axis by this, degrees (180: from the back)
  double focal_px = 1100.0;            // focal length in pixels
  int image_width = 1280;              // pixels
  int image_height = 960;              // pixels
  int num_constraints = 12;            // spread over the visible side
};

struct PhotoScene {
  Mesh model;               // the mesh to texture
  Mesh object;              // the photographed object (same vertex order as model)
  ProjectionMatrix camera;  // the photo's camera, object coordinates -> pixels
  int image_width = 0, image_height = 0;
  ImagePoints truth;                    // #V by 2: the true T(v), projection of object vertex v
  std::vector<char> visible;            // #V: object vertex v faces the camera (front side)
  std::vector<Constraint> constraints;  // vertex constraints, q_i = truth(p_i)
};

PhotoScene makePhotoScene(const PhotoSceneOptions& options = {});

/// The pinhole camera at `center` looking at `target` with +Z up in the picture: pixels
/// (x right, y down) = K R (X - center), focal length `focal_px`, principal point at the centre of
/// a width x height image. `target - center` must not be parallel to Z.
ProjectionMatrix lookAtCamera(const Eigen::Vector3d& center, const Eigen::Vector3d& target, double focal_px, int width,
                              int height);

/// Mean and max |T(v) - truth(v)| in pixels over the visible vertices.
struct ReprojectionError {
  double mean = 0, max = 0;
  int count = 0;
};
ReprojectionError reprojectionError(const PhotoScene& scene, const ImagePoints& T);

}  // namespace flexi
