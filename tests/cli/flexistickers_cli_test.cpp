// End-to-end tests of the `flexistickers` executable: real files, real process, exit codes.

#include <gtest/gtest.h>

#include "tests/cli/cli_test_util.h"
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

namespace {

namespace fs = std::filesystem;

using flexi::cli_test::CliRun;
CliRun run(const std::string& args) { return flexi::cli_test::runCli(args); }

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("flexi_cli_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  void write(const std::string& name, const std::string& text) const { std::ofstream(path(name)) << text; }
  fs::path dir_;
};

int countLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

TEST_F(CliTest, DemoThenMapWritesOneEntryPerInputVertexInFileOrder) {
  ASSERT_EQ(run("demo --out " + dir_.string()).exit_code, 0);
  for (const char* mode : {"affine", "similarity", "global-affine", "global-perspective"}) {
    const CliRun r = run("map --mesh " + path("model.obj") + " --constraints " + path("constraints.json") + " --mode " +
                         mode + " --cameras --out " + path("mapping.json"));
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    std::ifstream in(path("mapping.json"));
    const auto doc = nlohmann::json::parse(in);
    EXPECT_EQ(doc["mode"], mode);
    // The demo OBJ has 97 x 49 side vertices (seam duplicated) + 2 cap centres.
    ASSERT_EQ(doc["vertices"].size(), 97u * 49u + 2u);
    ASSERT_EQ(doc["distanceSum"].size(), doc["vertices"].size());
    ASSERT_EQ(doc["cameras"].size(), doc["vertices"].size());
    // Seam duplicates (column 96 repeats column 0) map to the same pixel.
    EXPECT_EQ(doc["vertices"][96], doc["vertices"][0]);
    EXPECT_EQ(doc["stats"]["constraints"], 12);
  }
}

TEST_F(CliTest, ModeOverridesTheFileAndAlphaBetaAreApplied) {
  ASSERT_EQ(run("demo --out " + dir_.string()).exit_code, 0);
  ASSERT_EQ(
      run("map --mesh " + path("model.obj") + " --constraints " + path("constraints.json") + " --out " + path("a.json"))
          .exit_code,
      0);
  ASSERT_EQ(run("map --mesh " + path("model.obj") + " --constraints " + path("constraints.json") +
                " --alpha 1e-5 --beta 3 --out " + path("b.json"))
                .exit_code,
            0);
  const auto a = nlohmann::json::parse(std::ifstream(path("a.json")));
  const auto b = nlohmann::json::parse(std::ifstream(path("b.json")));
  EXPECT_EQ(a["mode"], "similarity");  // the demo file's mode
  EXPECT_NE(a["vertices"], b["vertices"]);
  EXPECT_LT(b["stats"]["constraintErrorMax"].get<double>(), a["stats"]["constraintErrorMax"].get<double>());
}

TEST_F(CliTest, BadInputGivesOneLineOnStderrAndNonZeroExit) {
  ASSERT_EQ(run("demo --out " + dir_.string()).exit_code, 0);
  write("bad.json", R"({"constraints": [{"mesh": {"vertex": 999999}, "image": [1, 2]}]})");
  write(
      "two.json",
      R"({"mode": "affine", "constraints": [{"mesh": {"vertex": 1}, "image": [1, 2]}, {"mesh": {"vertex": 2}, "image": [3, 4]}]})");
  write("broken.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
  write("garbage.json", "{not json");
  const std::string mesh = path("model.obj"), cons = path("constraints.json"), out = path("o.json");
  const std::array<std::pair<std::string, std::string>, 8> cases = {{
      {"map --mesh " + path("missing.obj") + " --constraints " + cons + " --out " + out, "missing.obj"},
      {"map --mesh " + path("broken.obj") + " --constraints " + cons + " --out " + out, "broken.obj:4"},
      {"map --mesh " + mesh + " --constraints " + path("bad.json") + " --out " + out,
       "constraints[0].mesh.vertex: vertex 999999 does not exist"},
      {"map --mesh " + mesh + " --constraints " + path("two.json") + " --out " + out,
       "needs at least 3 constraints, got 2"},
      {"map --mesh " + mesh + " --constraints " + path("garbage.json") + " --out " + out, "not valid JSON"},
      {"map --mesh " + mesh + " --constraints " + cons + " --mode projective --out " + out, "--mode"},
      {"map --mesh " + mesh + " --constraints " + cons + " --alpha -1 --out " + out, "alpha must be a positive number"},
      {"map --mesh " + mesh + " --constraints " + cons + " --out " + path("no/such/dir/o.json"),
       "cannot open for writing"},
  }};
  for (const auto& [args, expected] : cases) {
    const CliRun r = run(args);
    EXPECT_NE(r.exit_code, 0) << args;
    EXPECT_EQ(countLines(r.stderr_text), 1) << args << "\n" << r.stderr_text;
    EXPECT_NE(r.stderr_text.find(expected), std::string::npos) << args << "\n" << r.stderr_text;
    EXPECT_NE(r.stderr_text.find("flexistickers: error: "), std::string::npos) << r.stderr_text;
  }
  EXPECT_NE(run("").exit_code, 0);
  EXPECT_NE(run("frobnicate").exit_code, 0);
}

TEST_F(CliTest, ConstraintFilesAreParsedWithDepthAndDuplicateLimits) {
  ASSERT_EQ(run("demo --out " + dir_.string()).exit_code, 0);
  std::string deep = R"({"constraints": [], "x": )";
  for (int k = 0; k < 100000; ++k) deep += "[";
  deep += std::string(100000, ']') + "}";
  write("deep.json", deep);
  write("dup.json", R"({"constraints": [], "constraints": []})");
  const std::string mesh = path("model.obj"), out = path("o.json");
  for (const auto& [file, expected] : {std::pair{"deep.json", "nested deeper than 64"},
                                       {"dup.json", "duplicate key \"constraints\""}}) {
    const CliRun r = run("map --mesh " + mesh + " --constraints " + path(file) + " --out " + out);
    EXPECT_EQ(r.exit_code, 1) << file << "\n" << r.stderr_text;
    EXPECT_NE(r.stderr_text.find(expected), std::string::npos) << r.stderr_text;
  }
}

TEST_F(CliTest, ServeRefusesABadSessionTtl) {
  for (const char* ttl : {"5w", "-1", "1.5h", "h", "9999999999999d"}) {
    const CliRun r = run(std::string("serve --port 0 --no-demo --data ") + path("data") + " --session-ttl=" + ttl);
    EXPECT_EQ(r.exit_code, 1) << ttl;
    EXPECT_NE(r.stderr_text.find("--session-ttl"), std::string::npos) << ttl << ": " << r.stderr_text;
  }
}

}  // namespace
