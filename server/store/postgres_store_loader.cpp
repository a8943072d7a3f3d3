// postgres_store.h's functions for the program: the module (postgres_module.h) opened on first use.
#include <mutex>

#include "core/common/module_loader.h"
#include "server/store/postgres_module.h"

namespace flexi::server {
namespace {

constexpr const char* kModuleFile = "libflexi_store_postgres.so";

Expected<const PostgresModuleV1*> module() {
  static std::once_flag once;
  static Expected<const PostgresModuleV1*> loaded = unimplemented("not loaded");
  std::call_once(once, [] {
    auto entry = loadModuleEntry(kModuleFile, "flexi_postgres_store_module");
    if (!entry) {
      loaded = Status(entry.status().code(), "no PostgreSQL support: " + entry.status().message());
      return;
    }
    const auto* m = reinterpret_cast<const PostgresModuleV1* (*)()>(*entry)();
    if (!m || m->abi != kPostgresModuleAbi) {
      loaded = unimplemented(std::string(kModuleFile) + " is from another build (module ABI " +
                             std::to_string(m ? m->abi : -1) + ", this executable's " +
                             std::to_string(kPostgresModuleAbi) + ")");
      return;
    }
    loaded = m;
  });
  return loaded;
}

}  // namespace

bool isPostgresConninfo(const std::string& spec) {
  return spec.rfind("postgresql://", 0) == 0 || spec.rfind("postgres://", 0) == 0;
}

std::string describeConninfo(const std::string& conninfo) {
  if (auto m = module()) return (*m)->describe(conninfo);
  // Without the module (and libpq) nothing can parse it: say only where, never who with what.
  const std::size_t scheme = conninfo.find("://");
  const std::size_t at = conninfo.find('@');
  if (scheme != std::string::npos && at != std::string::npos && at > scheme)
    return conninfo.substr(0, scheme + 3) + "…" + conninfo.substr(at);
  return conninfo.find("password") == std::string::npos ? conninfo : std::string("(a connection string)");
}

Expected<std::unique_ptr<SessionStore>> openPostgresStore(const std::string& conninfo,
                                                          const PostgresStoreOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(const PostgresModuleV1* m, module());
  return m->open(conninfo, options);
}

}  // namespace flexi::server
