#include "core/render/egl/egl_shaders.h"

namespace flexi::render::egl::shaders {
namespace {

// "#version" plus the C++ constants as macros, so that the layout qualifiers below name them.
std::string prelude() {
  std::string s = "#version 450 core\n";
  auto define = [&s](const char* name, int value) {
    s += "#define ";
    s += name;
    s += ' ';
    s += std::to_string(value);
    s += '\n';
  };
  define("DB_NDC_SCALE", kDbNdcScale);
  define("DB_DEPTH_RANGE", kDbDepthRange);
  define("TH_INV_SIZE", kThInvSize);
  define("VIS_IMAGE_SIZE", kVisImageSize);
  define("VIS_DB_SCALE", kVisDbScale);
  define("VIS_DB_SIZE", kVisDbSize);
  define("VIS_USE_DB", kVisUseDb);
  define("THRESHOLD_UNIT", kThresholdUnit);
  define("PAINT_NDC_SCALE", kPaintNdcScale);
  define("PAINT_HAS_WEIGHT", kPaintHasWeight);
  define("PAINT_FACING", kPaintFacing);
  define("PAINT_CULL_COS", kPaintCullCos);
  define("PHOTO_UNIT", kPhotoUnit);
  define("CO_WIDTH", kCoWidth);
  define("CO_INV_WIDTH", kCoInvWidth);
  define("CO_HAS_BASE", kCoHasBase);
  define("CO_HAS_DILATION", kCoHasDilation);
  define("CO_BASE_COLOR", kCoBaseColor);
  define("CO_UNIT16", kCoUnit16);
  define("CO_SRGB_STEPS", kCoSrgbSteps);
  define("CO_UNORM_STEPS", kCoUnormSteps);
  define("VQ_FIRST_WORD", kVqFirstWord);
  define("VQ_COUNT", kVqCount);
  define("VQ_LOCAL_SIZE", kVqLocalSize);
  // Finite test that a NaN fails too (a comparison with NaN is false).
  s += "bool isFinite(float x) { return abs(x) <= 3.40282347e38; }\n";
  return s;
}

// renderer.h's visibility rule. The threshold texture holds, per D-Buffer pixel c,
// B(c) + max(slack over the 3x3 pixels around c) + 1e-6 max(1, |B(c)|), or -inf where B(c) is
// empty (thresholdFragment), so the test is one fetch and one comparison.
const char* kVisibility = R"(
layout(binding = THRESHOLD_UNIT) uniform sampler2D uThreshold;
layout(location = VIS_IMAGE_SIZE) uniform vec2 uImageSize;
layout(location = VIS_DB_SCALE) uniform vec2 uDbScale;
layout(location = VIS_DB_SIZE) uniform vec2 uDbSize;
layout(location = VIS_USE_DB) uniform int uUseDb;

bool visibleAt(vec2 t, float f) {
  if (!(t.x >= 0.0 && t.y >= 0.0 && t.x < uImageSize.x && t.y < uImageSize.y)) return false;
  if (uUseDb == 0) return true;
  precise vec2 p = t * uDbScale;
  if (!(p.x < uDbSize.x && p.y < uDbSize.y) || !isFinite(f)) return false;
  return f <= texelFetch(uThreshold, ivec2(p), 0).r;
}
)";

}  // namespace

std::string fullscreenVertex() {
  // One triangle covering the viewport: (-1,-1), (3,-1), (-1,3).
  return prelude() + R"(
void main() {
  gl_Position = vec4(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID & 2) * 2 - 1), 0.0, 1.0);
}
)";
}

std::string dbufferVertex() {
  return prelude() + R"(
layout(std430, binding = 0) readonly buffer ImageXY { vec2 image_xy[]; };
layout(std430, binding = 1) readonly buffer Depth { float depth[]; };
layout(std430, binding = 2) readonly buffer Slack { float face_slack[]; };
layout(location = DB_NDC_SCALE) uniform vec2 uNdcScale;
layout(location = DB_DEPTH_RANGE) uniform vec2 uDepthRange;
noperspective out float vF;
flat out float vSlack;

void main() {
  int v = gl_VertexID, f = v / 3;
  vF = depth[v];
  vSlack = face_slack[f];
  // A face with a non-finite corner never wins (as in the CPU D-Buffer): all corners outside the
  // clip volume on one side, so the rasterizer drops it.
  if (!(isFinite(depth[3 * f]) && isFinite(depth[3 * f + 1]) && isFinite(depth[3 * f + 2]))) {
    gl_Position = vec4(2.0, 2.0, 0.0, 1.0);
    return;
  }
  // Window depth in [0, 0.5] (glClipControl ZERO_TO_ONE keeps it unchanged), so that the largest
  // F still passes GL_LESS against the cleared 1.0. GL_LESS lets the first drawn (lowest index)
  // face win ties.
  gl_Position = vec4(image_xy[v] * uNdcScale - 1.0, (vF - uDepthRange.x) * uDepthRange.y, 1.0);
}
)";
}

std::string dbufferFragment() {
  return prelude() + R"(
layout(early_fragment_tests) in;
noperspective in float vF;
flat in float vSlack;
layout(location = 0) out vec2 oDepthSlack;
void main() { oDepthSlack = vec2(vF, vSlack); }
)";
}

std::string thresholdFragment() {
  // The 3x3 slack maximum as four textureGathers of the 2x2 blocks around c (each gathers the
  // green channel of four texels), cheaper than nine fetches. Texels past the texture edge clamp
  // to it; texels past the layer's region (the scratch may be larger) were cleared to slack 0,
  // which, slack being >= 0, is the same as leaving them out.
  return prelude() + R"(
layout(binding = 0) uniform sampler2D uDepthSlack;
layout(location = TH_INV_SIZE) uniform vec2 uInvSize;
layout(location = 0) out float oThreshold;
void main() {
  ivec2 c = ivec2(gl_FragCoord.xy);
  float B = texelFetch(uDepthSlack, c, 0).r;
  if (!isFinite(B)) {
    oThreshold = uintBitsToFloat(0xff800000u);  // -inf: no finite f passes
    return;
  }
  vec2 p = vec2(c);
  vec4 s = max(max(textureGather(uDepthSlack, p * uInvSize, 1), textureGather(uDepthSlack, (p + vec2(1, 0)) * uInvSize, 1)),
               max(textureGather(uDepthSlack, (p + vec2(0, 1)) * uInvSize, 1),
                   textureGather(uDepthSlack, (p + vec2(1, 1)) * uInvSize, 1)));
  precise float threshold = B + max(max(s.x, s.y), max(s.z, s.w)) + 1e-6 * max(1.0, abs(B));
  oThreshold = threshold;
}
)";
}

std::string paintVertex() {
  return prelude() + R"(
layout(std430, binding = 0) readonly buffer AtlasXY { vec2 atlas_xy[]; };
layout(std430, binding = 1) readonly buffer ImageXY { vec2 image_xy[]; };
layout(std430, binding = 2) readonly buffer Depth { float depth[]; };
layout(std430, binding = 3) readonly buffer Weight { float weight[]; };
layout(std430, binding = 4) readonly buffer Lod { float face_lod[]; };
layout(std430, binding = 5) readonly buffer Normal { float normal[]; };
layout(std430, binding = 6) readonly buffer Toward { float toward[]; };
layout(location = PAINT_NDC_SCALE) uniform vec2 uNdcScale;
layout(location = PAINT_HAS_WEIGHT) uniform int uHasWeight;
layout(location = PAINT_FACING) uniform int uFacing;
noperspective out vec2 vT;
noperspective out float vF;
noperspective out float vW;
noperspective out vec3 vN;
noperspective out vec3 vU;
flat out float vLod;
void main() {
  int v = gl_VertexID;
  gl_Position = vec4(atlas_xy[v] * uNdcScale - 1.0, 0.0, 1.0);
  vT = image_xy[v];
  vF = depth[v];
  vW = uHasWeight != 0 ? weight[v] : 1.0;
  vLod = face_lod[v / 3];
  if (uFacing != 0) {
    vN = vec3(normal[3 * v], normal[3 * v + 1], normal[3 * v + 2]);
    vU = vec3(toward[3 * v], toward[3 * v + 1], toward[3 * v + 2]);
  } else {
    vN = vec3(0.0);
    vU = vec3(0.0);
  }
}
)";
}

std::string paintFragment(bool magnified) {
  // Faces with lod <= 0 are magnified: GL then samples level 0 bilinearly, exactly what lod 0
  // gives, and a constant lod lets the driver skip the per-pixel level selection (on llvmpipe the
  // costliest part of the sample).
  return prelude() + (magnified ? "#define PAINT_LOD 0.0\n" : "#define PAINT_LOD vLod\n") + kVisibility + R"(
layout(binding = PHOTO_UNIT) uniform sampler2D uPhoto;
noperspective in vec2 vT;
noperspective in float vF;
noperspective in float vW;
noperspective in vec3 vN;
noperspective in vec3 vU;
flat in float vLod;
layout(location = PAINT_FACING) uniform int uFacing;
layout(location = PAINT_CULL_COS) uniform float uCullCos;
layout(location = 0) out vec4 oCW;
layout(location = 1) out float oA;
// core/visibility/local_culling.h: facingCos and facingWeight.
float facingCos(vec3 n, vec3 u) {
  float len = sqrt(dot(n, n) * dot(u, u));
  return len > 0.0 ? dot(n, u) / len : 0.0;
}
float facingWeight(float c, float m) {
  float s = clamp((c - m) / (1.0 - m), 0.0, 1.0);
  return max(s * s, 1e-3);
}
void main() {
  if (!visibleAt(vT, vF)) discard;
  float w = vW;
  if (uFacing != 0) {
    float c = facingCos(vN, vU);
    if ((uFacing & 1) != 0 && !(c > uCullCos)) discard;
    if ((uFacing & 2) != 0) w *= facingWeight(c, uCullCos);
  }
  vec4 P = textureLod(uPhoto, vT / uImageSize, PAINT_LOD);
  oCW = vec4(w * P.rgb, w * P.a);
  oA = P.a;
}
)";
}

std::string compositeFragment() {
  // quantize8(linearToSrgb(l)) and quantize8(a) are step functions of a float. The C++ side
  // computes, with the engine's own functions, the least float reaching each step q = 1..255; the
  // shader takes the step its own formula gives (GPU pow is approximate) and settles it with one
  // of those bounds, so the result is bit-exact with the CPU for any pow within 2e-5 of the truth.
  return prelude() + R"(
layout(binding = 0) uniform sampler2D uCW;
layout(binding = 1) uniform sampler2D uA;
layout(binding = 2) uniform usampler2D uBase;
layout(binding = 3) uniform isampler2D uDilation;
layout(location = CO_WIDTH) uniform int uWidth;
layout(location = CO_INV_WIDTH) uniform float uInvWidth;
layout(location = CO_HAS_BASE) uniform int uHasBase;
layout(location = CO_HAS_DILATION) uniform int uHasDilation;
layout(location = CO_BASE_COLOR) uniform vec3 uBaseColor;
layout(location = CO_UNIT16) uniform float uUnit16;
layout(location = CO_SRGB_STEPS) uniform float uSrgbSteps[257];    // [0] = -inf, [256] = +inf
layout(location = CO_UNORM_STEPS) uniform float uUnormSteps[257];  // likewise
layout(location = 0) out uvec4 oColor;
layout(location = 1) out uint oPainted;  // own A > 0, before dilation: painted_texels

// q0 = floor(x - 0.01) for the step x = 255 s + 0.5 the shader's own formula gives: with any
// formula within 0.005 steps of the exact one, q0 is the exact step or the one below, and one
// comparison with the exact bound of step q0 + 1 decides.
uint srgbStep(float x, float v) {
  int q = clamp(int(x - 0.01), 0, 255);
  return uint(v >= uSrgbSteps[q + 1] ? q + 1 : q);
}
uint unormStep(float x, float v) {
  int q = clamp(int(x - 0.01), 0, 255);
  return uint(v >= uUnormSteps[q + 1] ? q + 1 : q);
}
uint encodeSrgb(float v) {
  float l = clamp(v, 0.0, 1.0);
  float s = l <= 0.0031308 ? l * 12.92 : 1.055 * pow(l, 1.0 / 2.4) - 0.055;
  return srgbStep(s * 255.0 + 0.5, v);
}
uint encodeUnorm(float v) { return unormStep(clamp(v, 0.0, 1.0) * 255.0 + 0.5, v); }

void main() {
  ivec2 own = ivec2(gl_FragCoord.xy), c = own;
  float ownA = texelFetch(uA, own, 0).r;
  if (uHasDilation != 0) {
    int k = texelFetch(uDilation, own, 0).r;
    if (k >= 0) {
      // k / width without integer division (slow in SIMD): the float quotient is within one of
      // the true one for every atlas size GL allows, and the remainder's sign corrects it.
      int y = int(float(k) * uInvWidth);
      int x = k - y * uWidth;
      if (x < 0) {
        y -= 1;
        x += uWidth;
      } else if (x >= uWidth) {
        y += 1;
        x -= uWidth;
      }
      c = ivec2(x, y);
    }
  }
  float A = c == own ? ownA : texelFetch(uA, c, 0).r;
  vec4 cw = texelFetch(uCW, c, 0);
  vec3 base = uHasBase != 0 ? vec3(texelFetch(uBase, c, 0).rgb) * uUnit16 : uBaseColor;
  precise float inv = cw.a > 0.0 ? 1.0 / cw.a : 0.0;
  precise vec3 rgb = A * (cw.rgb * inv) + (1.0 - A) * base;
  oColor = uvec4(encodeSrgb(rgb.r), encodeSrgb(rgb.g), encodeSrgb(rgb.b), encodeUnorm(A));
  oPainted = ownA > 0.0 ? 1u : 0u;
}
)";
}

std::string visibleCompute() {
  return prelude() + kVisibility + R"(
layout(local_size_x = VQ_LOCAL_SIZE) in;
layout(std430, binding = 0) readonly buffer ImageXY { vec2 image_xy[]; };
layout(std430, binding = 1) readonly buffer Depth { float depth[]; };
layout(std430, binding = 2) writeonly buffer Result { uint result[]; };
layout(location = VQ_FIRST_WORD) uniform uint uFirstWord;
layout(location = VQ_COUNT) uniform uint uCount;
void main() {
  uint word = uFirstWord + gl_GlobalInvocationID.x;
  uint first = 4u * word;
  if (first >= uCount) return;
  uint bits = 0u;
  for (uint k = 0u; k < 4u; ++k) {
    uint i = first + k;
    if (i < uCount && visibleAt(image_xy[i], depth[i])) bits |= 1u << (8u * k);
  }
  result[word] = bits;
}
)";
}

}  // namespace flexi::render::egl::shaders
