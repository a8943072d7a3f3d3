#include "core/common/json_parse.h"

#include <gtest/gtest.h>

#include <string>

namespace flexi {
namespace {

using nlohmann::json;

std::string nestedObjects(int depth) {
  std::string s;
  for (int k = 0; k < depth; ++k) s += "{\"a\":";
  return s + "1" + std::string(depth, '}');
}

std::string nestedArrays(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

TEST(JsonParse, GivesWhatNlohmannGivesForOrdinaryDocuments) {
  const std::string text =
      R"({"op": "add_constraint", "sticker": "s1", "mesh": {"face": 3, "bary": [0.25, 0.25, 0.5]},
          "image": [-1.5e3, 2], "big": 18446744073709551615, "neg": -9223372036854775808, "t": true,
          "n": null, "s": "\u00e9\n", "empty": {}, "list": [[], [{}], "x"]})";
  auto parsed = parseJson(text);
  ASSERT_TRUE(parsed) << parsed.status().toString();
  EXPECT_EQ(*parsed, json::parse(text));
  EXPECT_TRUE((*parsed)["big"].is_number_unsigned());
  EXPECT_TRUE((*parsed)["neg"].is_number_integer());
  EXPECT_EQ(*parseJson("  7 "), json(7));
  EXPECT_EQ(*parseJson("[1,2]"), json::array({1, 2}));
}

TEST(JsonParse, AcceptsExactlyMaxDepthAndRefusesOneMore) {
  // The top-level value is depth 1: 64 nested arrays are accepted, 65 are not.
  EXPECT_TRUE(parseJson(nestedArrays(64)));
  auto deep = parseJson(nestedArrays(65));
  ASSERT_FALSE(deep);
  EXPECT_EQ(deep.status().code(), StatusCode::kParseError);
  EXPECT_NE(deep.status().message().find("nested deeper than 64 levels"), std::string::npos)
      << deep.status().message();
  // Objects and arrays count alike.
  EXPECT_TRUE(parseJson(nestedObjects(64)));
  EXPECT_FALSE(parseJson(nestedObjects(65)));
  JsonParseOptions three;
  three.max_depth = 3;
  EXPECT_TRUE(parseJson(R"({"a": [{}]})", three));
  EXPECT_FALSE(parseJson(R"({"a": [{"b": []}]})", three));
}

TEST(JsonParse, RefusesHostileDepthWithoutBuildingIt) {
  // The edits of the remote crash (issue 12): 70,000 levels of objects, 300,000 of arrays, and a
  // 2.5M-deep array. Each is refused at level 65; nothing deep ever exists, so nothing recurses.
  auto objects = parseJson(R"({"op":"undo","x":)" + nestedObjects(70000) + "}");
  ASSERT_FALSE(objects);
  EXPECT_NE(objects.status().message().find("64"), std::string::npos);
  EXPECT_FALSE(parseJson(R"({"op":"undo","x":)" + nestedArrays(300000) + "}"));
  EXPECT_FALSE(parseJson(nestedArrays(2'500'000)));
  // Unbalanced (never closed) is refused as deep too, before the end of the text is reached.
  EXPECT_FALSE(parseJson(std::string(1'000'000, '[')));
}

TEST(JsonParse, RefusesDuplicateKeysNamingThem) {
  auto dup = parseJson(R"({"op": "undo", "op": "redo"})");
  ASSERT_FALSE(dup);
  EXPECT_EQ(dup.status().code(), StatusCode::kParseError);
  EXPECT_NE(dup.status().message().find("duplicate key \"op\""), std::string::npos) << dup.status().message();
  auto nested = parseJson(R"({"mesh": {"face": 1, "bary": [1, 0, 0], "face": 2}})");
  ASSERT_FALSE(nested);
  EXPECT_NE(nested.status().message().find("\"face\""), std::string::npos);
  // The same key in different objects is fine.
  EXPECT_TRUE(parseJson(R"({"a": {"x": 1}, "b": {"x": 2}, "c": [{"x": 3}, {"x": 4}]})"));
  // A control character in the key is not copied into the message.
  auto odd = parseJson("{\"a\\u0000b\": 1, \"a\\u0000b\": 2}");
  ASSERT_FALSE(odd);
  EXPECT_EQ(odd.status().message().find('\0'), std::string::npos);
  JsonParseOptions lenient;
  lenient.reject_duplicate_keys = false;
  auto last = parseJson(R"({"op": "undo", "op": "redo"})", lenient);
  ASSERT_TRUE(last);
  EXPECT_EQ((*last)["op"], "redo");
}

TEST(JsonParse, SyntaxErrorsSayWhere) {
  auto bad = parseJson(R"({"op": "add_constraint", "sticker": )");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.status().code(), StatusCode::kParseError);
  EXPECT_NE(bad.status().message().find("not valid JSON at byte"), std::string::npos) << bad.status().message();
  EXPECT_FALSE(parseJson(""));
  EXPECT_FALSE(parseJson("{} {}"));  // one value only
  EXPECT_FALSE(parseJson("[1,]"));
  EXPECT_FALSE(parseJson("1e99999"));  // overflows a double
}

}  // namespace
}  // namespace flexi
