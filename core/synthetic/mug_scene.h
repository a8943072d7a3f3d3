#pragma once
// The demo's photographed mug (paper Fig. 12): the model is a straight mug — an open-topped
// cylindrical body with a wall thickness (outer wall, rim, inner wall, inner and outer bottom) and a
// handle (an elliptic-arc tube whose ends sink into the wall); the photographed object has the same
// topology and vertex order but other proportions (wider, shorter, flared towards the rim, slightly
// bulged, a smaller handle), photographed from slightly above by a pinhole camera in strong
// perspective with the printed side facing it, the handle set back on the right. The true mapping
// of model vertex v is the projection of object vertex v (as in core/synthetic/photo_scene.h).
//
// The model's UVs are a proper atlas layout (every part its own island in [0, 1]², islands apart,
// none mirrored), so a server that reuses a mesh's own UVs paints into them as they are: the
// outside of the body is unwrapped to the band mugUvLayout().print (u around the mug, its middle on the
// side facing the camera, the seam behind the mug; v down from the rim), where the print of
// makeMugTexture (core/synthetic/procedural_texture.h) goes.
//
// Vertex order (both meshes): outer wall, rim, inner wall, inner bottom, outer bottom, handle; see
// MugLayout. Parts that meet share bit-identical positions (welded into one surface by the engine);
// the handle is its own connected component (the engine maps it with the global camera of the
// mapping's family, core/mapping/mls_moments.h).

#include <cstdint>

#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi {

/// Proportions of one mug (the model's or the photographed object's); lengths in mesh units.
struct MugShape {
  double radius_bottom = 1.0;      // outer radius at the base
  double radius_top = 1.0;         // outer radius at the rim (linear in between)
  double bulge = 0.0;              // extra outer radius at mid-height (sin profile)
  double height = 2.4;             // base to rim
  double wall = 0.1;               // wall thickness (inner radius = outer radius - wall)
  double bottom = 0.12;            // thickness of the bottom (the inner bottom's height)
  double handle_height = 0.55;     // centre of the handle's arc, fraction of the height
  double handle_offset = 0.18;     // centre of the arc outside the wall, mesh units
  double handle_reach = 0.55;      // semi-axis of the arc away from the body
  double handle_span = 0.72;       // semi-axis of the arc along the body's axis
  double handle_thickness = 0.18;  // tube diameter in the arc's plane
  double handle_width = 0.28;      // tube diameter across the arc's plane
};

struct MugSceneOptions {
  int segments = 128;        // around the axis (walls, rim, bottoms)
  int stacks = 48;           // along the outer wall
  int inner_stacks = 24;     // along the inner wall
  int bottom_rings = 8;      // rings of each bottom disc
  int handle_segments = 64;  // along the handle
  int handle_sides = 24;     // around the handle's tube
  MugShape model;            // the mesh to texture (defaults: a straight mug)
  MugShape object{.radius_bottom = 1.05,
                  .radius_top = 1.2,
                  .bulge = 0.05,
                  .height = 2.1,
                  .handle_height = 0.52,
                  .handle_offset = 0.14,
                  .handle_reach = 0.48,
                  .handle_span = 0.62,
                  .handle_thickness = 0.16,
                  .handle_width = 0.26};  // the photographed mug
  double handle_azimuth = 115.0;          // handle's direction from the printed front, degrees (camera's right)
  double camera_azimuth = 0.0;            // camera's direction from the printed front, degrees
  double camera_distance = 5.5;           // from the object's axis, horizontally, object units (strong perspective)
  double camera_elevation = 1.85;         // camera height above the object's mid-height
  double target_height = 0.45;            // the camera looks at the axis at this fraction of the height
  double focal_px = 1500.0;               // focal length in pixels
  int image_width = 1280;                 // pixels
  int image_height = 960;                 // pixels
  int num_constraints = 8;                // on the visible printed side, row by row
  int constraint_rows = 2;                // rows of constraints, evenly from constraint_low to constraint_high
  double constraint_spread = 60.0;        // constraints' azimuths span ± this around the camera's, degrees
  double constraint_low = 0.25;           // height of the lowest row, fraction of the outer wall's height
  double constraint_high = 0.75;          // height of the highest row
};

/// UV rectangles of the parts ([u0, u1] x [v0, v1], normalized, v down).
struct UvRect {
  double u0 = 0, v0 = 0, u1 = 0, v1 = 0;
};
struct MugUvLayout {
  UvRect print;  // outer wall: u around (its middle u faces the camera), v0 at the rim, v1 at the base
  UvRect inner, rim, inner_bottom, outer_bottom, handle;
};
/// Islands apart by at least 1% of the atlas side; print's aspect follows the model's outer wall
/// (circumference : height), so a texture laid out isometrically in texels is undistorted on it.
MugUvLayout mugUvLayout(const MugSceneOptions& options = {});

/// First vertex and count of each part in the meshes' vertex order.
struct MugLayout {
  struct Range {
    int32_t first = 0, count = 0;
    bool contains(int32_t v) const { return v >= first && v < first + count; }
  };
  Range outer_wall;  // (segments + 1) x (stacks + 1), row j (from the base) then column i
  Range rim, inner_wall, inner_bottom, outer_bottom, handle;
};
MugLayout mugLayout(const MugSceneOptions& options = {});

/// The scene. visible[v]: object vertex v faces the camera and is not hidden in the photo (depth
/// test of a synthetic render, core/synthetic/photo_render.h). Constraints are outer-wall
/// vertices of the printed side, all visible, on a grid of azimuths within ±constraint_spread of
/// the camera's and constraint_rows heights.
PhotoScene makeMugScene(const MugSceneOptions& options = {});

/// How the demo photographs it: the scene's image size, a soft blue-grey backdrop (sRGB 178, 190,
/// 204) and diffuse light from above, in front and to the left of the camera.
PhotoRenderOptions mugPhotoRenderOptions(const PhotoScene& scene);

/// makeMugTexture's options with the print placed on mugUvLayout(options).print.
MugTextureOptions mugTextureOptions(const MugSceneOptions& options = {});

}  // namespace flexi
