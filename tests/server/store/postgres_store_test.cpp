// What only the PostgreSQL store has: schema migrations under an advisory lock, its connections
// (broken ones replaced, timeouts), assets as rows. The shared contract is in
// session_store_contract_test.cpp. Cases that need a server skip without FLEXI_TEST_POSTGRES (the
// ctest store.postgresql provides one); those at the end need none.

#include "server/store/postgres_store.h"

#include <gtest/gtest.h>

#include <chrono>
#include <latch>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "server/store/sha256.h"
#include "tests/server/store/postgres_test_util.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

using testing::cat;
using testing::PgAdmin;
using testing::quoteIdent;
using testing::TempSchema;

class PostgresStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    conninfo_ = testing::testPostgresConninfo();
    if (conninfo_.empty()) GTEST_SKIP() << testing::kNoPostgresReason;
    schema_ = std::make_unique<TempSchema>(conninfo_);
    app_name_ = cat({"flexi_test_", schema_->name()});
  }
  PostgresStoreOptions options() const {
    PostgresStoreOptions o;
    o.schema = schema_->name();
    o.application_name = app_name_;
    o.pool_size = 2;
    return o;
  }
  std::unique_ptr<SessionStore> open(const PostgresStoreOptions& o) {
    Expected<std::unique_ptr<SessionStore>> store = openPostgresStore(conninfo_, o);
    if (!store) ADD_FAILURE() << store.status().toString();
    return store ? std::move(store).value() : nullptr;
  }
  std::unique_ptr<SessionStore> open() { return open(options()); }
  /// `table` of the test's schema, quoted.
  std::string table(const char* name) const { return cat({quoteIdent(schema_->name()), ".", name}); }

  /// Waits until one of the store's backends waits on a lock (the call under test is blocked).
  bool waitForLockWait(PgAdmin& admin) {
    for (int i = 0; i < 500; ++i) {
      if (admin.value("SELECT count(*) FROM pg_stat_activity WHERE application_name = $1 AND wait_event_type = 'Lock'",
                      {app_name_}) != "0")
        return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }

  std::string conninfo_;
  std::unique_ptr<TempSchema> schema_;
  std::string app_name_;
};

// ---- Schema and migrations --------------------------------------------------------------------------

TEST_F(PostgresStoreTest, OpenCreatesTheSchemaAndRecordsEachMigrationOnce) {
  for (int round = 0; round < 3; ++round) {  // the first creates, the others find it migrated
    auto store = open();
    ASSERT_TRUE(store);
  }
  PgAdmin admin(conninfo_);
  ASSERT_TRUE(admin.ok()) << admin.error();
  std::vector<std::string> versions =
      admin.column(cat({"SELECT version::text FROM ", table("schema_migrations"), " ORDER BY version"}));
  ASSERT_EQ(versions.size(), static_cast<std::size_t>(kPostgresSchemaVersion)) << admin.lastError();
  for (int v = 1; v <= kPostgresSchemaVersion; ++v) EXPECT_EQ(versions[v - 1], std::to_string(v));
  std::vector<std::string> tables =
      admin.column("SELECT tablename::text FROM pg_tables WHERE schemaname = $1 ORDER BY tablename", {schema_->name()});
  EXPECT_EQ(tables, (std::vector<std::string>{"asset_refs", "assets", "journal", "leases", "schema_migrations",
                                              "sessions", "snapshots"}));
  // Asset bytes out of line and uncompressed (they are compressed formats already).
  EXPECT_EQ(admin.value(cat({"SELECT attstorage::text FROM pg_attribute WHERE attrelid = '", table("assets"),
                             "'::regclass AND attname = 'bytes'"})),
            "e");
}

TEST_F(PostgresStoreTest, AVersion1SchemaIsMigratedToLeasesWithItsSessionsKept) {
  // A schema as the previous build left it (version 1: no leases): the open applies migration 2
  // and the sessions written before go on, now claimable and fenced.
  {
    auto store = open();
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("old", "{}"));
    ASSERT_TRUE(store->append("old", 0, "e1"));
  }
  PgAdmin admin(conninfo_);
  ASSERT_TRUE(admin.ok()) << admin.error();
  ASSERT_TRUE(admin.exec(cat({"DROP TABLE ", table("leases"), "; DELETE FROM ", table("schema_migrations"),
                              " WHERE version = 2"})))
      << admin.lastError();
  auto store = open();
  ASSERT_TRUE(store);
  EXPECT_EQ(admin.column(cat({"SELECT version::text FROM ", table("schema_migrations"), " ORDER BY version"})),
            (std::vector<std::string>{"1", "2"}));
  auto lease = store->claimLease("old", "node-a", std::chrono::seconds(60));
  ASSERT_TRUE(lease) << lease.status().toString();
  EXPECT_EQ(lease->epoch, 1u);
  auto rev = store->append("old", 1, "e2", LeaseFence{lease->owner, lease->epoch});
  ASSERT_TRUE(rev) << rev.status().toString();
  EXPECT_EQ(*rev, 2u);
}

TEST_F(PostgresStoreTest, NodesStartingTogetherMigrateOnce) {
  constexpr int kNodes = 4;
  std::latch start(kNodes);
  std::vector<Status> results(kNodes);
  std::vector<std::thread> threads;
  for (int i = 0; i < kNodes; ++i)
    threads.emplace_back([&, i] {
      start.arrive_and_wait();
      results[i] = openPostgresStore(conninfo_, options()).status();
    });
  for (std::thread& t : threads) t.join();
  for (const Status& s : results) EXPECT_TRUE(s) << s.toString();
  PgAdmin admin(conninfo_);
  EXPECT_EQ(admin.value(cat({"SELECT count(*) FROM ", table("schema_migrations")})),
            std::to_string(kPostgresSchemaVersion));
}

TEST_F(PostgresStoreTest, NewerSchemaVersionIsRefused) {
  { ASSERT_TRUE(open()); }
  PgAdmin admin(conninfo_);
  ASSERT_TRUE(admin.exec(cat({"INSERT INTO ", table("schema_migrations"), "(version, name) VALUES(99, 'future')"})))
      << admin.lastError();
  // A gap (2..98 missing) is refused too, but the version check comes first.
  Expected<std::unique_ptr<SessionStore>> store = openPostgresStore(conninfo_, options());
  ASSERT_FALSE(store);
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(store.status().message().find("schema version 99"), std::string::npos) << store.status().toString();
  EXPECT_NE(store.status().message().find("newer"), std::string::npos) << store.status().toString();
}

TEST_F(PostgresStoreTest, ForeignSchemaIsRefusedAndUntouched) {
  PgAdmin admin(conninfo_);
  ASSERT_TRUE(admin.exec(cat({"CREATE SCHEMA ", quoteIdent(schema_->name()), "; CREATE TABLE ", table("other"),
                              "(x integer); INSERT INTO ", table("other"), " VALUES(1)"})))
      << admin.lastError();
  Expected<std::unique_ptr<SessionStore>> store = openPostgresStore(conninfo_, options());
  ASSERT_FALSE(store);
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition) << store.status().toString();
  EXPECT_NE(store.status().message().find("not a FlexiStickers store"), std::string::npos) << store.status().toString();
  EXPECT_EQ(admin.value(cat({"SELECT count(*) FROM ", table("other")})), "1");
  EXPECT_EQ(admin.value("SELECT count(*) FROM pg_tables WHERE schemaname = $1", {schema_->name()}), "1");
}

// ---- Assets -----------------------------------------------------------------------------------------

TEST_F(PostgresStoreTest, AssetsAreRowsHashedByTheirBytes) {
  auto store = open();
  ASSERT_TRUE(store);
  std::mt19937 rng(5);
  std::string bytes(1 << 20, '\0');
  for (char& c : bytes) c = static_cast<char>(rng());
  Expected<std::string> id = store->putAsset(bytes, "image/png");
  ASSERT_TRUE(id) << id.status().toString();
  PgAdmin admin(conninfo_);
  // The server's own SHA-256 of the stored bytes is the id: nothing was escaped or re-encoded.
  EXPECT_EQ(admin.value(cat({"SELECT encode(sha256(bytes), 'hex') || ' ' || size::text || ' ' || "
                             "convert_from(media_type, 'UTF8') FROM ",
                             table("assets"), " WHERE id = $1"}),
                        {*id}),
            cat({*id, " ", std::to_string(bytes.size()), " image/png"}));
}

// ---- Connections ------------------------------------------------------------------------------------

TEST_F(PostgresStoreTest, ConnectionKilledMidCallIsAnIoErrorAndTheStoreRecovers) {
  auto store = open();
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  ASSERT_TRUE(store->append("s", 0, "e1"));
  // Hold the session row so that the next append waits on it, then kill the store's backend.
  PgAdmin holder(conninfo_), admin(conninfo_);
  ASSERT_TRUE(holder.exec(cat({"BEGIN; SELECT 1 FROM ", table("sessions"), " WHERE id = 's'::bytea FOR UPDATE"})))
      << holder.lastError();
  Expected<std::uint64_t> blocked = invalidArgument("not run");
  std::thread writer([&] { blocked = store->append("s", 1, "e2 (killed)"); });
  const bool waiting = waitForLockWait(admin);
  EXPECT_TRUE(waiting) << "the append never waited on the lock";
  EXPECT_GE(admin.terminate(app_name_), 1);
  writer.join();
  ASSERT_FALSE(blocked);
  EXPECT_EQ(blocked.status().code(), StatusCode::kUnavailable) << blocked.status().toString();  // 503, retry
  EXPECT_NE(blocked.status().message().find("connection to PostgreSQL lost"), std::string::npos)
      << blocked.status().toString();
  EXPECT_NE(blocked.status().message().find("appending to session 's'"), std::string::npos)
      << blocked.status().toString();
  ASSERT_TRUE(holder.exec("ROLLBACK")) << holder.lastError();

  // The same store goes on by itself: the killed backend never committed.
  Expected<SessionRecord> rec = store->loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->last_revision, 1u);
  Expected<std::uint64_t> next = store->append("s", 1, "e2");
  ASSERT_TRUE(next) << next.status().toString();
  EXPECT_EQ(*next, 2u);
}

TEST_F(PostgresStoreTest, IdleConnectionsClosedByTheServerAreReplacedWithoutErrors) {
  auto store = open();
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  PgAdmin admin(conninfo_);
  ASSERT_GE(admin.backends(app_name_), 1);
  EXPECT_GE(admin.terminate(app_name_), 1);  // a restart, an idle timeout or an operator would do the same
  for (int i = 0; i < 200 && admin.backends(app_name_) > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(admin.backends(app_name_), 0);
  // Every call succeeds: the dead idle connection is noticed before use and replaced.
  Expected<std::uint64_t> rev = store->append("s", 0, "e1");
  ASSERT_TRUE(rev) << rev.status().toString();
  EXPECT_EQ(*rev, 1u);
  EXPECT_TRUE(store->loadSession("s"));
  EXPECT_EQ(admin.backends(app_name_), 1);
}

TEST_F(PostgresStoreTest, StatementTimeoutIsAnIoErrorAndTheConnectionStaysUsable) {
  PostgresStoreOptions o = options();
  o.statement_timeout_ms = 300;
  auto store = open(o);
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  PgAdmin holder(conninfo_);
  ASSERT_TRUE(holder.exec(cat({"BEGIN; SELECT 1 FROM ", table("sessions"), " WHERE id = 's'::bytea FOR UPDATE"})))
      << holder.lastError();
  const auto t0 = std::chrono::steady_clock::now();
  Expected<std::uint64_t> rev = store->append("s", 0, "e1");
  const double waited_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_FALSE(rev);
  EXPECT_EQ(rev.status().code(), StatusCode::kIoError) << rev.status().toString();
  EXPECT_NE(rev.status().message().find("57014"), std::string::npos) << rev.status().toString();
  EXPECT_LT(waited_s, 5.0);
  ASSERT_TRUE(holder.exec("ROLLBACK"));
  EXPECT_EQ(store->loadSession("s")->last_revision, 0u);
  ASSERT_TRUE(store->append("s", 0, "e1"));
}

TEST_F(PostgresStoreTest, SynchronousCommitOffInTheConninfoIsOverridden) {
  // The store sets synchronous_commit = on per connection (and reads it back), whatever the
  // conninfo's options, the role or the database say; it opens and writes as usual.
  PgAdmin admin(conninfo_);
  const std::string conninfo = conninfo_ + " options='-c synchronous_commit=off'";
  PostgresStoreOptions o = options();
  Expected<std::unique_ptr<SessionStore>> store = openPostgresStore(conninfo, o);
  ASSERT_TRUE(store) << store.status().toString();
  ASSERT_TRUE((*store)->createSession("s", "{}"));
  ASSERT_TRUE((*store)->append("s", 0, "durable"));
}

// ---- Without a server -------------------------------------------------------------------------------

TEST(PostgresStoreNoServer, UnreachableServerIsUnavailableNotAHang) {
  const auto t0 = std::chrono::steady_clock::now();
  // Port 1 on the loopback: refused at once (no PostgreSQL there).
  Expected<std::unique_ptr<SessionStore>> store = openPostgresStore("host=127.0.0.1 port=1 connect_timeout=2");
  ASSERT_FALSE(store);
  EXPECT_EQ(store.status().code(), StatusCode::kUnavailable) << store.status().toString();
  EXPECT_NE(store.status().message().find("connecting to PostgreSQL at"), std::string::npos)
      << store.status().toString();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 10.0);
}

TEST(PostgresStoreNoServer, MalformedConninfoAndBadOptionsAreInvalidArguments) {
  EXPECT_EQ(openPostgresStore("host=x port").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(openPostgresStore("postgresql://u@h/db?nosuchparameter=1").status().code(), StatusCode::kInvalidArgument);
  PostgresStoreOptions o;
  o.pool_size = 0;
  EXPECT_EQ(openPostgresStore("postgresql://u@h/db", o).status().code(), StatusCode::kInvalidArgument);
  o = {};
  o.schema = "";
  EXPECT_EQ(openPostgresStore("postgresql://u@h/db", o).status().code(), StatusCode::kInvalidArgument);
  o = {};
  o.max_asset_bytes = std::size_t{1} << 30;  // PostgreSQL's limit for one value
  EXPECT_EQ(openPostgresStore("postgresql://u@h/db", o).status().code(), StatusCode::kInvalidArgument);
}

TEST(PostgresStoreNoServer, ConninfoIsRecognizedAndDescribedWithoutItsPassword) {
  EXPECT_TRUE(isPostgresConninfo("postgresql://u@h:5432/db"));
  EXPECT_TRUE(isPostgresConninfo("postgres://h/db"));
  EXPECT_FALSE(isPostgresConninfo("/var/lib/flexistickers"));
  EXPECT_FALSE(isPostgresConninfo("sqlite://x"));
  const std::string d = describeConninfo("postgresql://alice:s3cret@db.example.com:5433/flexi?sslmode=require");
  EXPECT_EQ(d, "host=db.example.com port=5433 dbname=flexi user=alice sslmode=require");
  EXPECT_EQ(describeConninfo("host=/run/postgresql dbname=flexi password=s3cret"), "host=/run/postgresql dbname=flexi");
  EXPECT_EQ(describeConninfo("postgresql://alice:s3cret@h:notaport:x/db?bad=%zz").find("s3cret"), std::string::npos);
}

}  // namespace
}  // namespace flexi::server
