#pragma once
// Procedural meshes for tests, benchmarks and the demo case.

#include "core/mesh/mesh.h"

namespace flexi {

/// Icosahedron subdivided `subdivisions` times and projected onto a sphere:
/// 20·4^s faces, 10·4^s + 2 vertices, nearly uniform triangles. Centred at the origin.
Mesh makeIcosphere(double radius, int subdivisions);

/// Latitude/longitude sphere with `rings` bands and `segments` around the axis (z), with UVs.
Mesh makeUVSphere(double radius, int rings, int segments);

/// Cylinder around the z axis from z = 0 to z = height, `segments` around and `stacks` along
/// the axis. The side has UVs (u around, v along the axis) with a seam at angle 0, where the
/// vertices are duplicated (same positions, different UVs) as in files exported by DCC tools.
/// With `capped`, fan-triangulated discs close both ends.
Mesh makeCylinder(double radius, double height, int segments, int stacks, bool capped);

/// Regular grid on the plane z = 0 covering [0, width] x [0, height], nx by ny cells, with UVs.
Mesh makeGrid(double width, double height, int nx, int ny);

}  // namespace flexi
