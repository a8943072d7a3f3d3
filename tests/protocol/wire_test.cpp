// The binary frame header of flexistickers.v1 (protocol/wire.h) against the byte layout the
// protocol README documents and the browser client reads.
#include "protocol/wire.h"

#include <gtest/gtest.h>

namespace flexi::protocol {
namespace {

TEST(Wire, FrameHeaderBytesAreTheDocumentedLayout) {
  const std::string h = encodeFrameHeader({FrameOpcode::kAtlas, FrameFormat::kJpeg, kFrameFlagPreview,
                                           0x0102030405060708ull, 1024, 768});
  ASSERT_EQ(h.size(), kFrameHeaderBytes);
  const unsigned char want[16] = {1, 2, 1, 0, 0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, 0x00, 0x04, 0x00, 0x03};
  for (int k = 0; k < 16; ++k) EXPECT_EQ(static_cast<unsigned char>(h[k]), want[k]) << "byte " << k;
  EXPECT_EQ(kSubprotocol, "flexistickers.v1");
}

TEST(Wire, DecodeInvertsEncodeAndRefusesWhatIsNotAHeader) {
  const FrameHeader in{FrameOpcode::kMesh, FrameFormat::kGlbDraco, 0, 42, 0, 0};
  const auto out = decodeFrameHeader(encodeFrameHeader(in) + "payload");
  ASSERT_TRUE(out);
  EXPECT_EQ(out->opcode, FrameOpcode::kMesh);
  EXPECT_EQ(out->format, FrameFormat::kGlbDraco);
  EXPECT_EQ(out->revision, 42u);
  EXPECT_FALSE(decodeFrameHeader(std::string(15, '\1')));
  std::string bad = encodeFrameHeader(in);
  bad[0] = 9;
  EXPECT_FALSE(decodeFrameHeader(bad));
  bad = encodeFrameHeader(in);
  bad[3] = 1;
  EXPECT_FALSE(decodeFrameHeader(bad));
  // Each opcode with its own formats only.
  EXPECT_FALSE(decodeFrameHeader(encodeFrameHeader({FrameOpcode::kMesh, FrameFormat::kPng, 0, 1, 0, 0})));
  EXPECT_FALSE(decodeFrameHeader(encodeFrameHeader({FrameOpcode::kAtlas, FrameFormat::kGlbDraco, 0, 1, 8, 8})));
  EXPECT_TRUE(decodeFrameHeader(encodeFrameHeader({FrameOpcode::kAtlas, FrameFormat::kPng, 0, 1, 8, 8})));
}

}  // namespace
}  // namespace flexi::protocol
