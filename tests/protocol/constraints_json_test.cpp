#include "protocol/constraints_json.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace flexi::protocol {
namespace {

namespace fs = std::filesystem;
const fs::path kExamples = fs::path(FLEXI_PROTOCOL_DIR) / "examples" / "constraints";

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(ConstraintsJson, ParsesTheIssueExample) {
  auto set = readConstraintSet((kExamples / "valid" / "similarity_vertex_and_face.json").string());
  ASSERT_TRUE(set.hasValue()) << set.status().toString();
  ASSERT_TRUE(set->mode.has_value());
  EXPECT_EQ(*set->mode, MappingMode::kSimilarity);
  ASSERT_EQ(set->constraints.size(), 2u);
  EXPECT_EQ(set->constraints[0].mesh.vertex, 17);
  EXPECT_EQ(set->constraints[0].image, Eigen::Vector2d(512.0, 300.5));
  EXPECT_FALSE(set->constraints[1].mesh.isVertex());
  EXPECT_EQ(set->constraints[1].mesh.face, 10);
  EXPECT_NEAR((set->constraints[1].mesh.bary - Eigen::Vector3d(0.2, 0.3, 0.5)).norm(), 0, 1e-15);
}

TEST(ConstraintsJson, EveryValidExampleParsesAndRoundTrips) {
  int count = 0;
  for (const auto& entry : fs::directory_iterator(kExamples / "valid")) {
    auto set = parseConstraintSet(slurp(entry.path()));
    ASSERT_TRUE(set.hasValue()) << entry.path() << ": " << set.status().toString();
    auto again = constraintSetFromJson(toJson(*set));
    ASSERT_TRUE(again.hasValue());
    EXPECT_EQ(toJson(*again), toJson(*set)) << entry.path();
    ++count;
  }
  EXPECT_GE(count, 3);
}

TEST(ConstraintsJson, EveryInvalidExampleFailsWithItsDocumentedMessage) {
  const auto manifest = nlohmann::json::parse(slurp(kExamples / "expected_errors.json"));
  int count = 0;
  for (const auto& entry : fs::directory_iterator(kExamples / "invalid")) {
    const std::string name = entry.path().filename().string();
    ASSERT_TRUE(manifest["cases"].contains(name)) << name << " has no entry in expected_errors.json";
    auto set = parseConstraintSet(slurp(entry.path()));
    ASSERT_FALSE(set.hasValue()) << name << " was accepted";
    const std::string expected = manifest["cases"][name]["error"];
    EXPECT_NE(set.status().message().find(expected), std::string::npos)
        << name << ": got \"" << set.status().message() << "\", expected it to contain \"" << expected << "\"";
    ++count;
  }
  EXPECT_EQ(count, static_cast<int>(manifest["cases"].size()));
}

TEST(ConstraintsJson, ValidatesIndicesAgainstTheMesh) {
  auto set = parseConstraintSet(R"({"constraints": [{"mesh": {"vertex": 3}, "image": [0, 0]},
                                                     {"mesh": {"face": 7, "bary": [0, 0, 1]}, "image": [1, 1]}]})");
  ASSERT_TRUE(set.hasValue());
  EXPECT_TRUE(validateAgainstMesh(*set, 4, 8).isOk());
  const Status v = validateAgainstMesh(*set, 3, 8);
  EXPECT_NE(v.message().find("constraints[0].mesh.vertex: vertex 3 does not exist (the mesh has 3 vertices)"),
            std::string::npos)
      << v.message();
  const Status f = validateAgainstMesh(*set, 4, 7);
  EXPECT_NE(f.message().find("constraints[1].mesh.face: face 7 does not exist"), std::string::npos) << f.message();
}

TEST(ConstraintsJson, RejectsNonObjectsAndWrongTypes) {
  EXPECT_FALSE(parseConstraintSet("[]").hasValue());
  EXPECT_FALSE(parseConstraintSet("").hasValue());
  auto s = parseConstraintSet(R"({"constraints": [{"mesh": {"vertex": "3"}, "image": [0, 0]}]})");
  ASSERT_FALSE(s.hasValue());
  EXPECT_NE(s.status().message().find("constraints[0].mesh.vertex: expected a non-negative integer, got \"3\""),
            std::string::npos);
  auto b = parseConstraintSet(R"({"constraints": [{"mesh": {"face": 1, "bary": [1.5, -0.5, 0]}, "image": [0, 0]}]})");
  ASSERT_FALSE(b.hasValue());
  EXPECT_NE(b.status().message().find("constraints[0].mesh.bary[0]: must lie in [0, 1]"), std::string::npos);
  auto big = parseConstraintSet(R"({"constraints": [{"mesh": {"vertex": 99999999999}, "image": [0, 0]}]})");
  EXPECT_FALSE(big.hasValue());
}

}  // namespace
}  // namespace flexi::protocol
