#pragma once
// SHA-256 (FIPS 180-4) through OpenSSL's libcrypto EVP interface: the content address of assets.

#include <string>
#include <string_view>

namespace flexi::server {

/// Lowercase hex SHA-256 of `bytes` (64 characters). Thread-safe. Throws InvariantError only if
/// libcrypto itself fails (out of memory), which is not a property of the input.
std::string sha256Hex(std::string_view bytes);

/// True when `id` has the form sha256Hex returns: exactly 64 characters from [0-9a-f].
bool isSha256Hex(std::string_view id);

}  // namespace flexi::server
