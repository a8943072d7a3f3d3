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
  // Where EGL can be made at all (llvmpipe included), kEgl gives it, whatever auto would choose.
  auto any = createEglRenderer();
  auto r = createRenderer({RendererKind::kEgl, 0});
  ASSERT_EQ(any.hasValue(), r.hasValue());
  if (r.hasValue()) {
    EXPECT_NE((*r)->name(), "cpu");
  }
}
#endif

}  // namespace
}  // namespace flexi::render
