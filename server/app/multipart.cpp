#include "server/app/multipart.h"

#include <algorithm>
#include <cctype>

namespace flexi::server {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return std::tolower(c); });
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// The value of parameter `key` in a header value like `form-data; name="a"; filename="b.png"`.
std::string parameter(std::string_view value, std::string_view key) {
  size_t pos = 0;
  while ((pos = value.find(';', pos)) != std::string_view::npos) {
    ++pos;
    std::string_view rest = trim(value.substr(pos));
    const size_t eq = rest.find('=');
    if (eq == std::string_view::npos) continue;
    if (lower(trim(rest.substr(0, eq))) != key) continue;
    std::string_view v = trim(rest.substr(eq + 1));
    if (!v.empty() && v.front() == '"') {
      std::string out;
      for (size_t k = 1; k < v.size() && v[k] != '"'; ++k) {
        if (v[k] == '\\' && k + 1 < v.size()) ++k;
        out += v[k];
      }
      return out;
    }
    return std::string(v.substr(0, v.find(';')));
  }
  return {};
}

}  // namespace

Expected<std::string> multipartBoundary(std::string_view content_type) {
  if (lower(trim(content_type.substr(0, content_type.find(';')))) != "multipart/form-data")
    return invalidArgument("expected Content-Type multipart/form-data, got \"" + std::string(content_type) + "\"");
  std::string b = parameter(content_type, "boundary");
  // It is multipart, but malformed: a parse error (400), not the wrong media type (415).
  if (b.empty()) return parseError("multipart/form-data without a boundary parameter");
  if (b.size() > 70)
    return parseError("multipart/form-data boundary of " + std::to_string(b.size()) +
                      " characters; RFC 2046 allows at most 70");
  return b;
}

Expected<std::vector<FormPart>> parseMultipart(std::string_view body, std::string_view boundary, size_t max_parts) {
  const std::string delim = "--" + std::string(boundary);
  std::vector<FormPart> parts;
  size_t pos = body.find(delim);
  if (pos == std::string_view::npos) return parseError("multipart body: the opening boundary is missing");
  pos += delim.size();
  for (;;) {
    if (body.substr(pos, 2) == "--") return parts;  // closing boundary
    if (body.substr(pos, 2) != "\r\n") return parseError("multipart body: a boundary is not followed by CRLF");
    pos += 2;
    const size_t headers_end = body.find("\r\n\r\n", pos);
    if (headers_end == std::string_view::npos) return parseError("multipart body: a part's headers do not end");
    FormPart part;
    bool form_data = false;
    for (size_t line = pos; line < headers_end;) {
      size_t eol = body.find("\r\n", line);
      if (eol == std::string_view::npos || eol > headers_end) eol = headers_end;
      const std::string_view header = body.substr(line, eol - line);
      const size_t colon = header.find(':');
      if (colon != std::string_view::npos) {
        const std::string key = lower(trim(header.substr(0, colon)));
        const std::string_view value = trim(header.substr(colon + 1));
        if (key == "content-disposition") {
          form_data = lower(trim(value.substr(0, value.find(';')))) == "form-data";
          part.name = parameter(value, "name");
          part.filename = parameter(value, "filename");
        } else if (key == "content-type") {
          part.content_type = std::string(value);
        }
      }
      line = eol + 2;
    }
    if (!form_data || part.name.empty())
      return parseError("multipart body: part " + std::to_string(parts.size() + 1) +
                        " has no Content-Disposition: form-data with a name");
    const size_t start = headers_end + 4;
    const size_t next = body.find("\r\n" + delim, start);
    if (next == std::string_view::npos)
      return parseError("multipart body: part \"" + part.name + "\" is not closed by a boundary (truncated upload?)");
    part.body = body.substr(start, next - start);
    parts.push_back(std::move(part));
    if (parts.size() > max_parts) return parseError("multipart body: more than " + std::to_string(max_parts) + " parts");
    pos = next + 2 + delim.size();
  }
}

}  // namespace flexi::server
