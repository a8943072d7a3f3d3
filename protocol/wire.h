#pragma once
// The fixed parts of the WebSocket protocol flexistickers.v1 (protocol/README.md): the subprotocol
// name and the 16-byte header of every binary frame the server sends. The browser client names the
// same values in web_client/src/protocol.js (OPCODE_*, FORMAT_*, FRAME_HEADER_BYTES); the golden
// examples and the JS unit tests keep the two in step.
//
// Header layout, little endian:
//   [0] opcode, [1] format, [2] flags, [3] 0, [4..11] revision (uint64),
//   [12..13] width, [14..15] height (uint16, texels; 0 for a mesh); the payload follows.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace flexi::protocol {

/// The WebSocket subprotocol of /v1/sessions/{id}/ws.
inline constexpr std::string_view kSubprotocol = "flexistickers.v1";

inline constexpr std::size_t kFrameHeaderBytes = 16;

enum class FrameOpcode : std::uint8_t {
  kAtlas = 1,  // an atlas frame (then its "frame" message)
  kMesh = 2,   // the session's mesh, once on join
};

enum class FrameFormat : std::uint8_t {
  kPng = 1,        // full-resolution atlas frames: RGBA, alpha = sticker coverage
  kJpeg = 2,       // preview frames during drags: RGB
  kGlbDraco = 3,   // the mesh: GLB with KHR_draco_mesh_compression
};

/// The close code of a deleted session's WebSocket (DELETE /v1/sessions/{id}, --session-ttl):
/// application range 4000-4999, 4404 as in HTTP's 404. A client should not reconnect.
inline constexpr std::uint16_t kCloseSessionDeleted = 4404;
/// The close code of a session that is (now) owned by another node of a scale-out deployment: this
/// node lost or never had its lease (protocol/README.md "Several nodes"). 4503 as in HTTP's 503:
/// the client should reconnect at once (the balancer routes it to the owner; should the lease
/// still be expiring, the next try finds it claimed), resync from the hello and re-send its
/// unacknowledged edits with their request ids.
inline constexpr std::uint16_t kCloseSessionMoved = 4503;

/// flags, bit 0: a preview (half resolution).
inline constexpr std::uint8_t kFrameFlagPreview = 1;

struct FrameHeader {
  FrameOpcode opcode = FrameOpcode::kAtlas;
  FrameFormat format = FrameFormat::kPng;
  std::uint8_t flags = 0;
  std::uint64_t revision = 0;
  int width = 0, height = 0;  // 0..65535
};

/// The 16 header bytes for `h` (width and height are cut to 16 bits).
std::string encodeFrameHeader(const FrameHeader& h);
/// The header at the start of a binary message; nullopt when it is shorter than 16 bytes, byte 3 is
/// not 0, the opcode is none of the above, or the format is not the opcode's (a mesh is
/// kGlbDraco, an atlas frame kPng or kJpeg).
std::optional<FrameHeader> decodeFrameHeader(std::string_view message);

}  // namespace flexi::protocol
