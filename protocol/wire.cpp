#include "protocol/wire.h"

namespace flexi::protocol {

std::string encodeFrameHeader(const FrameHeader& h) {
  std::string out(kFrameHeaderBytes, '\0');
  out[0] = static_cast<char>(h.opcode);
  out[1] = static_cast<char>(h.format);
  out[2] = static_cast<char>(h.flags);
  for (int k = 0; k < 8; ++k) out[4 + k] = static_cast<char>((h.revision >> (8 * k)) & 0xff);
  out[12] = static_cast<char>(h.width & 0xff);
  out[13] = static_cast<char>((h.width >> 8) & 0xff);
  out[14] = static_cast<char>(h.height & 0xff);
  out[15] = static_cast<char>((h.height >> 8) & 0xff);
  return out;
}

std::optional<FrameHeader> decodeFrameHeader(std::string_view m) {
  if (m.size() < kFrameHeaderBytes || m[3] != 0) return std::nullopt;
  auto u8 = [&](size_t i) { return static_cast<std::uint8_t>(m[i]); };
  FrameHeader h;
  if (u8(0) != 1 && u8(0) != 2) return std::nullopt;
  // A mesh is a Draco GLB; an atlas frame PNG or JPEG (as web_client/src/protocol.js checks).
  if (u8(0) == 2 ? u8(1) != 3 : (u8(1) != 1 && u8(1) != 2)) return std::nullopt;
  h.opcode = static_cast<FrameOpcode>(u8(0));
  h.format = static_cast<FrameFormat>(u8(1));
  h.flags = u8(2);
  for (int k = 7; k >= 0; --k) h.revision = (h.revision << 8) | u8(4 + static_cast<size_t>(k));
  h.width = u8(12) | (u8(13) << 8);
  h.height = u8(14) | (u8(15) << 8);
  return h;
}

}  // namespace flexi::protocol
