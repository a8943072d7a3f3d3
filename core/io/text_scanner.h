#pragma once
// Tokenising helpers shared by the text mesh readers (OBJ, OFF, ASCII PLY). Internal to core/io.

#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

namespace flexi::io_detail {

inline bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

/// First character at or after `p` that is not a blank (space, tab, CR, VT, FF); `end` if none.
inline const char* skipBlanks(const char* p, const char* end) {
  while (p != end && isBlank(*p)) ++p;
  return p;
}

/// First blank (or `end`) at or after `p`.
inline const char* skipToken(const char* p, const char* end) {
  while (p != end && !isBlank(*p)) ++p;
  return p;
}

/// Parses all of `token` as a decimal floating-point number ("1", "-2.5e3", "+1", "nan", "inf").
/// Values beyond the double range become +-inf (callers reject them as non-finite); values too
/// small become 0 or subnormal. False when the token is not a number.
inline bool parseDouble(std::string_view token, double* out) {
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
    if (!token.empty() && (token.front() == '+' || token.front() == '-')) return false;
  }
  const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), *out);
  if (ptr != token.data() + token.size()) return false;
  if (ec == std::errc::result_out_of_range) {
    const std::string copy(token);  // strtod rounds to inf / 0 the way a reader should
    *out = std::strtod(copy.c_str(), nullptr);
    return true;
  }
  return ec == std::errc();
}

/// Parses all of `token` as a decimal integer ("12", "-3", "+4"). False otherwise or on overflow.
inline bool parseInt64(std::string_view token, int64_t* out) {
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
    if (!token.empty() && (token.front() == '+' || token.front() == '-')) return false;
  }
  const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), *out);
  return ec == std::errc() && ptr == token.data() + token.size();
}

/// `token` in single quotes for an error message, cut to 40 characters, control bytes as '?'.
inline std::string quoted(std::string_view token) {
  std::string s = "'";
  for (size_t i = 0; i < token.size() && i < 40; ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    s += (c < 0x20 || c >= 0x7f) ? '?' : static_cast<char>(c);
  }
  if (token.size() > 40) s += "...";
  return s + "'";
}

}  // namespace flexi::io_detail
