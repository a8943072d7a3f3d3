#include "server/store/sha256.h"

#include <gtest/gtest.h>

#include <string>

namespace flexi::server {
namespace {

// FIPS 180-2 appendix B and the empty message.
TEST(StoreSha256, KnownVectors) {
  EXPECT_EQ(sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(sha256Hex(std::string(1000000, 'a')), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // Embedded NULs are bytes like any other.
  EXPECT_NE(sha256Hex(std::string("a\0b", 3)), sha256Hex("ab"));
}

TEST(StoreSha256, IdForm) {
  EXPECT_TRUE(isSha256Hex(sha256Hex("x")));
  EXPECT_FALSE(isSha256Hex(""));
  EXPECT_FALSE(isSha256Hex(std::string(63, 'a')));
  EXPECT_FALSE(isSha256Hex(std::string(65, 'a')));
  EXPECT_FALSE(isSha256Hex(std::string(64, 'A')));  // lowercase only
  EXPECT_FALSE(isSha256Hex(std::string(62, 'a') + "/."));
  EXPECT_FALSE(isSha256Hex("../../../../../../../../../../../../../../../../../../../etc/passwd"));
}

}  // namespace
}  // namespace flexi::server
