// The entry point createRenderer() looks up in libflexi_render_egl.so (egl_backend.h).
#include "core/render/egl/egl_backend.h"

namespace flexi::render {
namespace {

class EglBackendImpl final : public EglBackend {
 public:
  Expected<std::unique_ptr<Renderer>> create(const EglRendererOptions& options) const override {
    return createEglRenderer(options);
  }
};

}  // namespace
}  // namespace flexi::render

extern "C" __attribute__((visibility("default"))) const flexi::render::EglBackend* flexi_render_egl_backend(int abi) {
  static const flexi::render::EglBackendImpl backend;
  return abi == flexi::render::kEglBackendAbi ? &backend : nullptr;
}
