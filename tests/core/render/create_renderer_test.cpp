// createRenderer: which backend each kind gives, and that auto explains a CPU choice.
#include <gtest/gtest.h>

#include <string>

#include "core/render/renderer.h"
#ifdef FLEXI_WITH_EGL
#include "core/render/egl/egl_renderer.h"
#endif

namespace flexi::render {
namespace {

TEST(CreateRenderer, CpuIsAlwaysAvailable) {
  std::string note = "stale";
  auto r = createRenderer({RendererKind::kCpu, 1}, &note);
  ASSERT_TRUE(r.hasValue()) << r.status().toString();
  EXPECT_EQ((*r)->name(), "cpu");
  EXPECT_TRUE(note.empty());
}

TEST(CreateRenderer, AutoTakesEglOnlyOnAGpuAndSaysWhyOtherwise) {
  bool gpu = false;
#ifdef FLEXI_WITH_EGL
  EglRendererOptions hardware_only;
  hardware_only.allow_software = false;
  gpu = createEglRenderer(hardware_only).hasValue();
#endif
  std::string note;
  auto r = createRenderer({RendererKind::kAuto, 0}, &note);
  ASSERT_TRUE(r.hasValue()) << r.status().toString();
  if (gpu) {
    EXPECT_NE((*r)->name(), "cpu");
    EXPECT_TRUE(note.empty()) << note;
  } else {
    EXPECT_EQ((*r)->name(), "cpu");
    EXPECT_NE(note.find("auto:"), std::string::npos) << note;
  }
}

#ifdef FLEXI_WITH_EGL
TEST(CreateRenderer, EglAcceptsASoftwareRasterizer) {
  // kEgl takes any EGL context, Mesa's llvmpipe included, whatever auto would choose. This build has
  // the EGL backend and tools/install_deps.sh installs Mesa's EGL (libegl-mesa0, libgl1-mesa-dri), so
  // a context must be possible here: without one this fails instead of comparing two failures.
  auto any = createEglRenderer();
  ASSERT_TRUE(any.hasValue()) << "no EGL context can be made here: " << any.status().toString()
                              << " (apt-get install libegl-mesa0 libgl1-mesa-dri)";
  auto r = createRenderer({RendererKind::kEgl, 0});
  ASSERT_TRUE(r.hasValue()) << r.status().toString();
  EXPECT_EQ((*r)->name().rfind("egl (", 0), 0u) << (*r)->name();
}
#endif

}  // namespace
}  // namespace flexi::render
