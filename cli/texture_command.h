#pragma once
// `flexistickers texture`: mesh + photos + constraints → textured model (GLB / OBJ) and atlas.

#include <string>
#include <vector>

#include "core/texturing/texturing_engine.h"

namespace flexi::cli {

struct TextureArgs {
  std::string mesh;
  std::string image, constraints;    // the first sticker (optional when --sticker is given)
  std::vector<std::string> stickers;  // more stickers: IMG C.json pairs, flattened
  std::string out;                    // .glb or .obj
  std::string atlas_out;              // optional PNG of the atlas (alpha = sticker coverage)
  std::string mode;                   // overrides every constraint file's mode
  std::string renderer = "auto";
  std::string texture_format = "png";
  // Defaults are the engine's (core/texturing/texturing_engine.h), but for the photo size: a local
  // run reads the user's own files, so it accepts 4x the pixels a shared server does.
  int atlas_size = TexturingOptions{}.atlas_size;
  int dbuffer_max_side = PaintOptions{}.dbuffer_max_side;
  long long max_image_pixels = 1LL << 28;
  // masks[k]: the mask image of sticker k (the --image sticker first, then each --sticker), ""
  // for none; main.cpp fills it from the order of the --mask options on the command line.
  std::vector<std::string> masks;
  double cull_cos = LocalCullOptions{}.min_cos;  // local culling threshold (cosine of the grazing angle)
  bool no_local_cull = false;
  bool no_dbuffer = false;
  bool draco = false;
  bool regenerate_atlas = false;
  bool quiet = false;
};

/// Runs the command; returns the process exit code (errors: one line on stderr, exit 1).
int runTexture(const TextureArgs& args);

}  // namespace flexi::cli
