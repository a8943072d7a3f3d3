#pragma once
// Static files from one root directory (the web client's folder), with no way out of it.
// A pure request -> response function: testable without sockets, usable as (part of) an HttpHandler.

#include "core/common/status.h"
#include "server/transport/handler.h"

#include <filesystem>
#include <string_view>

namespace flexi::server {

/// Content-Type for a file name by its extension (case-insensitive): .html .js .mjs .css .json .png
/// .jpg/.jpeg .svg .wasm .glb .gltf .bin .map .txt .ico .webp; anything else
/// application/octet-stream. Text types carry "; charset=utf-8".
std::string_view contentTypeFor(const std::filesystem::path& file);

class StaticFiles {
 public:
  /// `root` must be an existing directory; it is made canonical once (symlinks in the root path
  /// itself are fine). kIoError when it is not a directory.
  static Expected<StaticFiles> open(const std::filesystem::path& root);

  /// Maps a request target ("/a/b.js?v=3"; the query is ignored) to a regular file under the root.
  /// Refused with kInvalidArgument (-> 400): not starting with '/', bad %-escapes, NUL, backslash,
  /// a ".." segment (also %2e%2e), any segment starting with '.' is allowed except "." and "..".
  /// Refused with kFailedPrecondition (-> 403): resolves (through symlinks) outside the root.
  /// kIoError (-> 404): nothing there. A directory maps to its index.html.
  Expected<std::filesystem::path> resolve(std::string_view target) const;

  /// GET/HEAD -> 200 with Content-Type, Content-Length, Last-Modified, X-Content-Type-Options:
  /// nosniff (HEAD: same header, no body); 304 when If-Modified-Since matches; other methods ->
  /// 405 with Allow: GET, HEAD; refusals as in resolve() (400 / 403 / 404, text bodies).
  HttpResponse serve(const Request& req) const;

  const std::filesystem::path& root() const { return root_; }

 private:
  explicit StaticFiles(std::filesystem::path root) : root_(std::move(root)) {}
  std::filesystem::path root_;  // canonical
};

}  // namespace flexi::server
