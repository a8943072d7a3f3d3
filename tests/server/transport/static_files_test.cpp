// StaticFiles without sockets: path traversal refused in every spelling, content types, index.html.
#include "server/transport/static_files.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <unistd.h>

namespace flexi::server {
namespace {

namespace fs = std::filesystem;

/// root/ {index.html, app.js, style.CSS, model.glb, sub/index.html, empty_dir/, in_link -> app.js,
/// out_dir -> ../outside, out_file -> ../outside/secret.txt}; outside/secret.txt next to root.
class StaticFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = fs::temp_directory_path() / ("flexi_static_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(base_);
    root_ = base_ / "root";
    fs::create_directories(root_ / "sub");
    fs::create_directories(root_ / "empty_dir");
    fs::create_directories(base_ / "outside");
    write(root_ / "index.html", "<h1>root</h1>");
    write(root_ / "app.js", "console.log(1);");
    write(root_ / "style.CSS", "body{}");
    write(root_ / "model.glb", "glTF");
    write(root_ / "sub" / "index.html", "<h1>sub</h1>");
    write(base_ / "outside" / "secret.txt", "secret");
    fs::create_symlink(root_ / "app.js", root_ / "in_link.js");
    fs::create_directory_symlink(base_ / "outside", root_ / "out_dir");
    fs::create_symlink(base_ / "outside" / "secret.txt", root_ / "out_file.txt");
    Expected<StaticFiles> files = StaticFiles::open(root_);
    ASSERT_TRUE(files) << files.status().toString();
    files_.emplace(std::move(files).value());
  }
  void TearDown() override { fs::remove_all(base_); }

  static void write(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

  HttpResponse get(const std::string& target, http::verb verb = http::verb::get) const {
    Request req{verb, target, 11};
    return files_->serve(req);
  }
  static unsigned statusOf(const HttpResponse& res) {
    return std::visit([](const auto& r) { return r.result_int(); }, res);
  }
  static std::string headerOf(const HttpResponse& res, http::field f) {
    return std::visit([&](const auto& r) { return std::string(r[f]); }, res);
  }

  fs::path base_, root_;
  std::optional<StaticFiles> files_;
};

TEST_F(StaticFilesTest, RefusesTraversalInEverySpelling) {
  const std::vector<std::string> attacks = {
      "/../etc/passwd", "/%2e%2e/x", "/%2E%2E/outside/secret.txt", "/a/../../x", "/..\\x", "/sub/%2e%2e/%2e%2e/outside/secret.txt",
      "/..%2foutside/secret.txt", "/%5c..%5cx", "/a%00b", "/%zz", "/%2", "relative/app.js", "",
  };
  for (const std::string& t : attacks) {
    Expected<fs::path> p = files_->resolve(t);
    EXPECT_FALSE(p) << t << " resolved to " << (p ? p->string() : "");
    EXPECT_EQ(statusOf(get(t)), 400u) << t;
  }
}

TEST_F(StaticFilesTest, RefusesSymlinksThatLeaveTheRoot) {
  EXPECT_EQ(files_->resolve("/out_dir/secret.txt").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(files_->resolve("/out_file.txt").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(statusOf(get("/out_dir/secret.txt")), 403u);
  EXPECT_EQ(statusOf(get("/out_file.txt")), 403u);
  // A symlink that stays inside is fine.
  ASSERT_TRUE(files_->resolve("/in_link.js"));
  EXPECT_EQ(*files_->resolve("/in_link.js"), fs::canonical(root_ / "app.js"));
  EXPECT_EQ(statusOf(get("/in_link.js")), 200u);
}

TEST_F(StaticFilesTest, ServesFilesWithTheirContentTypes) {
  auto res = get("/app.js?v=3");
  ASSERT_EQ(statusOf(res), 200u);
  ASSERT_TRUE(std::holds_alternative<FileResponse>(res));
  EXPECT_EQ(headerOf(res, http::field::content_type), "text/javascript; charset=utf-8");
  EXPECT_EQ(headerOf(res, http::field::content_length), "15");
  EXPECT_FALSE(headerOf(res, http::field::last_modified).empty());
  EXPECT_EQ(headerOf(get("/style.CSS"), http::field::content_type), "text/css; charset=utf-8");
  EXPECT_EQ(headerOf(get("/model.glb"), http::field::content_type), "model/gltf-binary");

  const std::vector<std::pair<std::string, std::string>> types = {
      {"a.html", "text/html; charset=utf-8"}, {"a.mjs", "text/javascript; charset=utf-8"},
      {"a.json", "application/json"},         {"a.png", "image/png"},
      {"a.JPG", "image/jpeg"},                {"a.svg", "image/svg+xml"},
      {"a.wasm", "application/wasm"},         {"a.bin", "application/octet-stream"},
      {"a.map", "application/json"},          {"noext", "application/octet-stream"},
  };
  for (const auto& [name, type] : types) EXPECT_EQ(contentTypeFor(name), type) << name;
}

TEST_F(StaticFilesTest, DirectoriesServeTheirIndexAndMissingIs404) {
  EXPECT_EQ(*files_->resolve("/"), fs::canonical(root_ / "index.html"));
  EXPECT_EQ(*files_->resolve("/sub"), fs::canonical(root_ / "sub" / "index.html"));
  EXPECT_EQ(*files_->resolve("/sub/"), fs::canonical(root_ / "sub" / "index.html"));
  EXPECT_EQ(*files_->resolve("//sub/./index.html"), fs::canonical(root_ / "sub" / "index.html"));
  EXPECT_EQ(headerOf(get("/"), http::field::content_type), "text/html; charset=utf-8");
  EXPECT_EQ(statusOf(get("/empty_dir/")), 404u);
  EXPECT_EQ(statusOf(get("/missing.js")), 404u);
  EXPECT_EQ(statusOf(get("/sub/missing/deeper.js")), 404u);
}

TEST_F(StaticFilesTest, OnlyGetAndHeadAndConditionalGet) {
  auto post = get("/app.js", http::verb::post);
  EXPECT_EQ(statusOf(post), 405u);
  EXPECT_EQ(headerOf(post, http::field::allow), "GET, HEAD");
  EXPECT_EQ(statusOf(get("/app.js", http::verb::delete_)), 405u);

  auto head = get("/app.js", http::verb::head);
  ASSERT_EQ(statusOf(head), 200u);
  ASSERT_TRUE(std::holds_alternative<Response>(head));
  EXPECT_EQ(headerOf(head, http::field::content_length), "15");
  EXPECT_TRUE(std::get<Response>(head).body().empty());

  Request req{http::verb::get, "/app.js", 11};
  req.set(http::field::if_modified_since, headerOf(get("/app.js"), http::field::last_modified));
  EXPECT_EQ(statusOf(files_->serve(req)), 304u);
}

TEST(StaticFilesOpen, RootMustBeADirectory) {
  EXPECT_EQ(StaticFiles::open("/definitely/not/here").status().code(), StatusCode::kIoError);
}

}  // namespace
}  // namespace flexi::server
