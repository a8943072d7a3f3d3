// The router of server/app/api.h without sockets: every operation of protocol/openapi.json reaches
// a handler (nothing documented answers "no such resource" or 405), a documented path with another
// method is 405 naming exactly the documented methods in Allow, HEAD is answered wherever GET is,
// and the bearer token guards /v1 but not the operational routes.
#include "server/app/api.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "core/io/obj_writer.h"
#include "core/mesh/primitives.h"
#include "server/store/sqlite_store.h"

namespace flexi::server {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

class ApiRouting : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("flexi_api_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    ASSERT_TRUE(writeObj(makeCylinder(1.0, 2.0, 16, 4, true), (dir_ / "m.obj").string()).isOk());
    std::ifstream in(dir_ / "m.obj", std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    obj_ = s.str();
    auto store = openSqliteStore((dir_ / "store").string());
    ASSERT_TRUE(store.hasValue()) << store.status().toString();
    ManagerOptions o;
    o.texturing.atlas_size = 256;
    o.texturing.renderer.kind = render::RendererKind::kCpu;
    sessions_ = std::make_unique<SessionManager>(std::move(store).value(), o);
  }
  void TearDown() override {
    sessions_.reset();
    fs::remove_all(dir_);
  }
  std::string newSession() {
    auto s = sessions_->create(obj_, "obj");
    if (!s) ADD_FAILURE() << s.status().toString();
    return s ? (*s)->id() : std::string("no-session");
  }
  static Response call(Api& api, http::verb verb, const std::string& target, const std::string& token = {}) {
    Request req{verb, target, 11};
    if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
    return std::get<Response>(api.handle(std::move(req)));
  }
  static json openapi() {
    std::ifstream in(fs::path(FLEXI_PROTOCOL_DIR) / "openapi.json");
    return json::parse(in);
  }
  // `pattern` with its {parameters} filled: {id} with `id`, the others with ids nothing has.
  static std::string fill(std::string pattern, const std::string& id) {
    for (size_t at; (at = pattern.find('{')) != std::string::npos;) {
      const size_t end = pattern.find('}', at);
      const std::string name = pattern.substr(at + 1, end - at - 1);
      pattern.replace(at, end - at + 1, name == "id" ? id : "x9");
    }
    return pattern;
  }

  static std::string upper(std::string s) {
    for (char& ch : s) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
    return s;
  }

  fs::path dir_;
  std::string obj_;
  std::unique_ptr<SessionManager> sessions_;
};

TEST_F(ApiRouting, EveryDocumentedOperationReachesAHandlerAndOtherMethodsAre405) {
  Api api(*sessions_, {});
  const std::string id = newSession();
  const json spec = openapi();
  const std::set<std::string> verbs = {"get", "post", "patch", "delete", "put"};
  int operations = 0;
  for (const auto& [pattern, item] : spec["paths"].items()) {
    std::set<std::string> documented;
    for (const auto& [method, op] : item.items())
      if (verbs.count(method)) documented.insert(method);
    ASSERT_FALSE(documented.empty()) << pattern;
    for (const std::string& method : documented) {
      SCOPED_TRACE(method + " " + pattern);
      // A DELETE of the session itself gets a session of its own: the others still need theirs.
      const std::string target = fill(pattern, method == "delete" && pattern == "/v1/sessions/{id}" ? newSession() : id);
      const Response r = call(api, http::string_to_verb(upper(method)), target);
      EXPECT_NE(r.result_int(), 405u) << r.body();
      EXPECT_EQ(r.body().find("no such resource"), std::string::npos) << r.result_int() << " " << r.body();
      ++operations;
    }
    // PUT is documented nowhere: 405, and Allow lists exactly the documented methods (HEAD with GET).
    const Response put = call(api, http::verb::put, fill(pattern, id));
    EXPECT_EQ(put.result_int(), 405u) << pattern << ": " << put.body();
    std::set<std::string> allowed;
    std::string allow(put[http::field::allow]);
    for (size_t start = 0; start <= allow.size();) {
      const size_t comma = allow.find(", ", start);
      allowed.insert(allow.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (comma == std::string::npos) break;
      start = comma + 2;
    }
    std::set<std::string> want;
    for (const std::string& m : documented) {
      want.insert(upper(m));
      if (m == "get") want.insert("HEAD");
    }
    EXPECT_EQ(allowed, want) << pattern << ": Allow: " << allow;
    EXPECT_NE(put.body().find("PUT"), std::string::npos) << put.body();
  }
  EXPECT_EQ(operations, 24) << "protocol/openapi.json changed: check this test's expectations";
  // And what is not documented is 404, naming the target.
  const Response none = call(api, http::verb::get, "/v1/sessions/" + id + "/nothing-here");
  EXPECT_EQ(none.result_int(), 404u);
  EXPECT_NE(none.body().find("nothing-here"), std::string::npos) << none.body();
}

TEST_F(ApiRouting, HeadIsAnsweredWhereGetIs) {
  Api api(*sessions_, {});
  const std::string id = newSession();
  for (const std::string& target : std::vector<std::string>{"/healthz", "/readyz", "/metrics", "/v1/sessions/" + id,
                                   "/v1/sessions/" + id + "/model.glb", "/v1/sessions/" + id + "/atlas"}) {
    const Response head = call(api, http::verb::head, target);
    const Response get = call(api, http::verb::get, target);
    EXPECT_EQ(head.result_int(), 200u) << target << ": " << head.body();
    EXPECT_EQ(head[http::field::content_type], get[http::field::content_type]) << target;
  }
  EXPECT_EQ(call(api, http::verb::head, "/v1/sessions/" + id + "/undo").result_int(), 405u);
}

TEST_F(ApiRouting, TheBearerTokenGuardsV1ButNotTheOperationalRoutes) {
  ApiOptions o;
  o.bearer_token = "s3cret";
  Api api(*sessions_, o);
  const std::string id = newSession();
  for (const std::string& target : std::vector<std::string>{"/v1/sessions/" + id, "/v1/openapi.json", "/v1/demo"}) {
    const Response no = call(api, http::verb::get, target);
    EXPECT_EQ(no.result_int(), 401u) << target;
    EXPECT_EQ(no[http::field::www_authenticate], "Bearer") << target;
    EXPECT_EQ(call(api, http::verb::get, target, "wrong").result_int(), 401u) << target;
  }
  EXPECT_EQ(call(api, http::verb::get, "/v1/sessions/" + id, "s3cret").result_int(), 200u);
  // A wrong method is 405 before the token is looked at (nothing about the resource is told).
  EXPECT_EQ(call(api, http::verb::put, "/v1/sessions/" + id).result_int(), 405u);
  for (const char* target : {"/healthz", "/readyz", "/metrics"})
    EXPECT_EQ(call(api, http::verb::get, target).result_int(), 200u) << target;
}

}  // namespace
}  // namespace flexi::server
