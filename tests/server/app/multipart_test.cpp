// multipart/form-data parsing (server/app/multipart.h).
#include "server/app/multipart.h"

#include <gtest/gtest.h>

namespace flexi::server {
namespace {

TEST(Multipart, BoundaryFromTheContentType) {
  EXPECT_EQ(*multipartBoundary("multipart/form-data; boundary=abc123"), "abc123");
  EXPECT_EQ(*multipartBoundary("Multipart/Form-Data; charset=x; boundary=\"a b\""), "a b");
  EXPECT_FALSE(multipartBoundary("application/json").hasValue());
  EXPECT_FALSE(multipartBoundary("multipart/form-data").hasValue());
}

TEST(Multipart, PartsWithNamesFileNamesTypesAndBinaryBodies) {
  const std::string binary("\x00\x01\r\n--not-the-boundary\r\n\xff", 25);
  const std::string body = "preamble\r\n--B\r\n"
                           "Content-Disposition: form-data; name=\"mesh\"; filename=\"model.obj\"\r\n"
                           "Content-Type: model/obj\r\n\r\n"
                           "v 0 0 0\r\n"
                           "\r\n--B\r\n"
                           "content-disposition: form-data; name=image; filename=\"a \\\"b\\\".png\"\r\n\r\n" +
                           binary +
                           "\r\n--B\r\n"
                           "Content-Disposition: form-data; name=\"atlas_size\"\r\n\r\n"
                           "512\r\n--B--\r\n";
  auto parts = parseMultipart(body, "B");
  ASSERT_TRUE(parts.hasValue()) << parts.status().toString();
  ASSERT_EQ(parts->size(), 3u);
  EXPECT_EQ((*parts)[0].name, "mesh");
  EXPECT_EQ((*parts)[0].filename, "model.obj");
  EXPECT_EQ((*parts)[0].content_type, "model/obj");
  EXPECT_EQ((*parts)[0].body, "v 0 0 0\r\n");
  EXPECT_EQ((*parts)[1].name, "image");
  EXPECT_EQ((*parts)[1].filename, "a \"b\".png");
  EXPECT_EQ((*parts)[1].body, binary);
  EXPECT_EQ((*parts)[2].body, "512");
}

TEST(Multipart, MalformedBodiesAreErrorsThatSayWhy) {
  auto err = [](const std::string& body) {
    auto r = parseMultipart(body, "B", 2);
    EXPECT_FALSE(r.hasValue()) << body;
    return r ? std::string() : r.status().message();
  };
  EXPECT_NE(err("no boundary at all").find("opening boundary"), std::string::npos);
  EXPECT_NE(err("--B\r\nContent-Disposition: form-data; name=\"a\"\r\n\r\ntruncated").find("truncated"),
            std::string::npos);
  EXPECT_NE(err("--B\r\nContent-Disposition: form-data; name=\"a\"").find("headers do not end"), std::string::npos);
  EXPECT_NE(err("--B\r\nContent-Type: text/plain\r\n\r\nx\r\n--B--").find("Content-Disposition"), std::string::npos);
  EXPECT_NE(err("--Bgarbage").find("CRLF"), std::string::npos);
  std::string many;
  for (int k = 0; k < 3; ++k) many += "--B\r\nContent-Disposition: form-data; name=\"p\"\r\n\r\nx\r\n";
  EXPECT_NE(err(many + "--B--").find("more than 2 parts"), std::string::npos);
  auto empty = parseMultipart("--B--\r\n", "B");
  ASSERT_TRUE(empty.hasValue());
  EXPECT_TRUE(empty->empty());
}

}  // namespace
}  // namespace flexi::server
