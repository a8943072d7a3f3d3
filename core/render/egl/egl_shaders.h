#pragma once
// GLSL 4.50 core sources of the EGL backend's passes (renderer.h gives every formula) and the
// uniform locations, texture units and storage-buffer bindings the C++ side sets for them.
//
// Streams are read by vertex pulling: each LayerGeometry vector is uploaded unchanged as a shader
// storage buffer and the vertex shader indexes it with gl_VertexID (corner) or gl_VertexID / 3
// (face), so no stream is repacked on the CPU. Positions map to NDC without a y flip
// (ndc = 2 xy / size - 1): window row j is our row j, and glReadPixels returns the top row first.

#include <string>

namespace flexi::render::egl::shaders {

// Pass 1 (dbufferVertex / dbufferFragment): SSBOs 0 image_xy, 1 depth, 2 face_slack.
inline constexpr int kDbNdcScale = 0;    // vec2: 2 / image size (image pixels → NDC)
inline constexpr int kDbDepthRange = 1;  // vec2: (least finite F, 0.5 / (F range)) → window depth in [0, 0.5]

// Threshold pass (fullscreenVertex / thresholdFragment): unit 0 the pass-1 (F, slack) texture.
inline constexpr int kThInvSize = 0;  // vec2: 1 / the pass-1 texture's size

// The visibility rule (paintFragment and visibleCompute): unit 1 the layer's threshold texture.
inline constexpr int kVisImageSize = 10;  // vec2: source image size
inline constexpr int kVisDbScale = 11;    // vec2: D-Buffer pixels per image pixel
inline constexpr int kVisDbSize = 12;     // vec2: D-Buffer size
inline constexpr int kVisUseDb = 13;      // int: 1 when the layer uses its D-Buffer
inline constexpr int kThresholdUnit = 1;

// Pass 2 (paintVertex / paintFragment): SSBOs 0 atlas_xy, 1 image_xy, 2 depth, 3 weight,
// 4 face_lod, 5 normal, 6 toward (read only when kPaintFacing is not 0); unit 0 the photo's mip pyramid; outputs 0 (C.rgb, W) added, 1 A by GL_MAX. Drawn
// through an index buffer listing the magnified faces (lod <= 0) first, each class with its
// program; gl_VertexID is then the index, so the streams stay in face order.
inline constexpr int kPaintNdcScale = 0;   // vec2: 2 / atlas size
inline constexpr int kPaintHasWeight = 1;  // int: 0 → weight 1 everywhere (empty weight stream)
inline constexpr int kPaintFacing = 2;     // int: bit 0 local_cull, bit 1 view_weight
inline constexpr int kPaintCullCos = 3;    // float: the layer's cull_cos
inline constexpr int kPhotoUnit = 0;

// Composite (fullscreenVertex / compositeFragment): units 0 (C.rgb, W), 1 A, 2 base (RGBA16UI),
// 3 dilation (R32I); outputs 0 RGBA8UI (the atlas), 1 R8UI (1 where the texel's own A > 0).
inline constexpr int kCoWidth = 0;                        // int: atlas width (dilation index → texel)
inline constexpr int kCoHasBase = 1;                      // int
inline constexpr int kCoHasDilation = 2;                  // int
inline constexpr int kCoBaseColor = 3;                    // vec3: linear base colour where there is no base image
inline constexpr int kCoUnit16 = 4;                       // float: 1 / 65535 (as the CPU computes it)
inline constexpr int kCoInvWidth = 5;                     // float: 1 / atlas width
inline constexpr int kCoSrgbSteps = 10;                   // float[257]: see quantizationSteps()
inline constexpr int kCoUnormSteps = kCoSrgbSteps + 257;  // float[257]

// Visibility queries (visibleCompute): SSBOs 0 image_xy, 1 depth, 2 packed result (4 points per
// uint, one byte each, little endian); 64 invocations per group, 4 points per invocation.
inline constexpr int kVqFirstWord = 20;  // uint: first result word of this dispatch
inline constexpr int kVqCount = 21;      // uint: number of points
inline constexpr int kVqLocalSize = 64;

std::string fullscreenVertex();
std::string dbufferVertex();
std::string dbufferFragment();
std::string thresholdFragment();
std::string paintVertex();
std::string paintFragment(bool magnified);  // for faces with lod <= 0 (NaN included)
std::string compositeFragment();
std::string visibleCompute();

}  // namespace flexi::render::egl::shaders
