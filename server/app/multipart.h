#pragma once
// multipart/form-data request bodies (RFC 7578), as asset pipelines send them to POST /v1/texture:
// the parts with their names, file names, content types and bytes. The whole body is in memory
// (bounded by the transport's body limit), so parts are views into it.

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace flexi::server {

struct FormPart {
  std::string name;          // Content-Disposition name
  std::string filename;      // Content-Disposition filename, or empty
  std::string content_type;  // the part's Content-Type, or empty
  std::string_view body;     // into the request body
};

/// The boundary parameter of a multipart/form-data Content-Type. kInvalidArgument when the type is
/// another one (a 415 for HTTP); kParseError when it is multipart/form-data without a boundary or
/// with one longer than RFC 2046's 70 characters (malformed: a 400).
Expected<std::string> multipartBoundary(std::string_view content_type);

/// Splits `body` at `boundary`. Errors (kParseError, naming what is wrong): no opening boundary,
/// a part without headers' end or without Content-Disposition form-data name, a missing closing
/// boundary (a truncated upload), more than max_parts parts.
Expected<std::vector<FormPart>> parseMultipart(std::string_view body, std::string_view boundary,
                                               size_t max_parts = 64);

}  // namespace flexi::server
