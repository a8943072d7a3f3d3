#include "server/transport/static_files.h"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <ctime>
#include <string>
#include <vector>

namespace flexi::server {

namespace fs = std::filesystem;

std::string_view contentTypeFor(const fs::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  struct Entry {
    std::string_view ext, type;
  };
  static constexpr Entry kTypes[] = {
      {".html", "text/html; charset=utf-8"},
      {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".map", "application/json"},
      {".txt", "text/plain; charset=utf-8"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"},
      {".webp", "image/webp"},
      {".ico", "image/x-icon"},
      {".svg", "image/svg+xml"},
      {".wasm", "application/wasm"},
      {".glb", "model/gltf-binary"},
      {".gltf", "model/gltf+json"},
      {".bin", "application/octet-stream"},
  };
  for (const Entry& e : kTypes)
    if (e.ext == ext) return e.type;
  return "application/octet-stream";
}

namespace {

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/// True when `inner` (canonical) is `root` (canonical) or below it, compared component-wise.
bool isWithin(const fs::path& inner, const fs::path& root) {
  auto r = root.begin();
  auto i = inner.begin();
  for (; r != root.end(); ++r, ++i) {
    if (i == inner.end() || *i != *r) return false;
  }
  return true;
}

std::string httpDate(std::time_t t) {
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  const std::size_t n = std::strftime(buf, sizeof buf, "%a, %d %b %Y %H:%M:%S GMT", &tm);
  return std::string(buf, n);
}

Response textResponse(const Request& req, http::status status, std::string body) {
  return makeTextResponse(req, status, std::move(body) + "\n");
}

}  // namespace

Expected<StaticFiles> StaticFiles::open(const fs::path& root) {
  std::error_code ec;
  fs::path canonical = fs::canonical(root, ec);
  if (ec) return ioError("static files root '" + root.string() + "': " + ec.message());
  if (!fs::is_directory(canonical, ec)) return ioError("static files root '" + root.string() + "' is not a directory");
  return StaticFiles(std::move(canonical));
}

Expected<fs::path> StaticFiles::resolve(std::string_view target) const {
  const std::size_t end = target.find_first_of("?#");
  const std::string_view raw = target.substr(0, end);
  if (raw.empty() || raw.front() != '/') return invalidArgument("target must be an absolute path");

  // Percent-decode once (a double-encoded "%252e" stays the literal file name "%2e").
  std::string decoded;
  decoded.reserve(raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i) {
    if (raw[i] != '%') {
      decoded.push_back(raw[i]);
      continue;
    }
    if (i + 2 >= raw.size()) return invalidArgument("truncated %-escape");
    const int hi = hexValue(raw[i + 1]), lo = hexValue(raw[i + 2]);
    if (hi < 0 || lo < 0) return invalidArgument("bad %-escape");
    decoded.push_back(static_cast<char>(hi * 16 + lo));
    i += 2;
  }
  if (decoded.find('\0') != std::string::npos) return invalidArgument("NUL in path");
  if (decoded.find('\\') != std::string::npos) return invalidArgument("backslash in path");

  // Split into segments; "." and empty ones are skipped, ".." refused outright (never resolved).
  fs::path relative;
  std::string_view rest(decoded);
  while (!rest.empty()) {
    const std::size_t slash = rest.find('/');
    const std::string_view seg = rest.substr(0, slash);
    rest = slash == std::string_view::npos ? std::string_view{} : rest.substr(slash + 1);
    if (seg.empty() || seg == ".") continue;
    if (seg == "..") return invalidArgument("'..' in path");
    relative /= fs::path(std::string(seg));
  }

  std::error_code ec;
  fs::path candidate = fs::weakly_canonical(root_ / relative, ec);
  if (ec) return ioError("not found");
  if (!isWithin(candidate, root_)) return failedPrecondition("outside the static root");
  if (fs::is_directory(candidate, ec)) {
    candidate = fs::weakly_canonical(candidate / "index.html", ec);
    if (ec) return ioError("not found");
    if (!isWithin(candidate, root_)) return failedPrecondition("outside the static root");
  }
  if (!fs::is_regular_file(candidate, ec)) return ioError("not found");
  return candidate;
}

HttpResponse StaticFiles::serve(const Request& req) const {
  if (req.method() != http::verb::get && req.method() != http::verb::head) {
    Response res = textResponse(req, http::status::method_not_allowed, "method not allowed");
    res.set(http::field::allow, "GET, HEAD");
    return res;
  }
  const auto target = req.target();
  Expected<fs::path> path = resolve(std::string_view(target.data(), target.size()));
  if (!path) {
    switch (path.status().code()) {
      case StatusCode::kInvalidArgument:
        return textResponse(req, http::status::bad_request, "bad path");
      case StatusCode::kFailedPrecondition:
        return textResponse(req, http::status::forbidden, "forbidden");
      default:
        return textResponse(req, http::status::not_found, "not found");
    }
  }

  struct stat st {};
  if (::stat(path->c_str(), &st) != 0) return textResponse(req, http::status::not_found, "not found");
  const std::string last_modified = httpDate(st.st_mtime);
  const std::string content_type(contentTypeFor(*path));

  auto set_common = [&](auto& res) {
    res.set(http::field::content_type, content_type);
    res.set(http::field::last_modified, last_modified);
    res.set("X-Content-Type-Options", "nosniff");
    res.keep_alive(req.keep_alive());
  };

  const auto ims = req[http::field::if_modified_since];
  if (!ims.empty() && std::string_view(ims.data(), ims.size()) == last_modified) {
    Response res{http::status::not_modified, req.version()};
    set_common(res);
    res.erase(http::field::content_type);
    return res;
  }

  if (req.method() == http::verb::head) {
    Response res{http::status::ok, req.version()};
    set_common(res);
    res.content_length(static_cast<std::uint64_t>(st.st_size));
    return res;
  }

  boost::beast::error_code ec;
  http::file_body::value_type body;
  body.open(path->c_str(), boost::beast::file_mode::scan, ec);
  if (ec) return textResponse(req, http::status::not_found, "not found");
  const std::uint64_t size = body.size();
  FileResponse res{std::piecewise_construct, std::make_tuple(std::move(body)),
                   std::make_tuple(http::status::ok, req.version())};
  set_common(res);
  res.content_length(size);
  return res;
}

}  // namespace flexi::server
