// SessionManager limits and the OBJ download, without sockets (the Api router called directly).
#include "server/app/session_manager.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/io/obj_writer.h"
#include "core/mesh/primitives.h"
#include "server/app/api.h"
#include "server/store/sqlite_store.h"

namespace flexi::server {
namespace {

struct Fixture {
  std::filesystem::path dir;
  std::string obj;
  Fixture() {
    dir = std::filesystem::temp_directory_path() /
          ("flexi_manager_" + std::to_string(::getpid()) + "_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir);
    EXPECT_TRUE(writeObj(makeCylinder(1.0, 2.0, 16, 4, true), (dir / "m.obj").string()).isOk());
    std::ifstream in(dir / "m.obj", std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    obj = s.str();
  }
  ~Fixture() { std::filesystem::remove_all(dir); }
};

ManagerOptions small() {
  ManagerOptions o;
  o.texturing.atlas_size = 256;
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  return o;
}

TEST(SessionManager, TheSessionLimitRefusesCreationWith503) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  ManagerOptions o = small();
  o.max_sessions = 1;
  SessionManager sessions(std::move(store).value(), o);
  ASSERT_TRUE(sessions.create(f.obj, "obj").hasValue());
  auto second = sessions.create(f.obj, "obj");
  ASSERT_FALSE(second.hasValue());
  EXPECT_EQ(second.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(second.status().message().find("maximum of 1 sessions"), std::string::npos);
  Api api(sessions, {});
  Request req{http::verb::post, "/v1/sessions?format=obj", 11};
  req.body() = f.obj;
  auto res = std::get<Response>(api.handle(req));
  EXPECT_EQ(res.result_int(), 503u);
  EXPECT_EQ(res[http::field::retry_after], "3600");
  EXPECT_NE(res.body().find("maximum of 1 sessions"), std::string::npos) << res.body();
}

TEST(SessionManager, ObjDownloadIsAZipOfObjMtlAndPng) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  SessionManager sessions(std::move(store).value(), small());
  auto s = sessions.create(f.obj, "obj");
  ASSERT_TRUE(s.hasValue()) << s.status().toString();
  Api api(sessions, {});
  Request req{http::verb::get, "/v1/sessions/" + (*s)->id() + "/model.zip", 11};
  auto res = std::get<Response>(api.handle(req));
  ASSERT_EQ(res.result_int(), 200u) << res.body();
  EXPECT_EQ(res[http::field::content_type], "application/zip");
  const std::string& zip = res.body();
  ASSERT_GT(zip.size(), 100u);
  EXPECT_EQ(zip.substr(0, 4), std::string("PK\x03\x04", 4));
  for (const char* name : {"model.obj", "model.mtl", "model.png"}) EXPECT_NE(zip.find(name), std::string::npos) << name;
}

}  // namespace
}  // namespace flexi::server
