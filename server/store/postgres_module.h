#pragma once
// The PostgreSQL store lives in a module of its own, lib/flexistickers/libflexi_store_postgres.so:
// libpq brings Kerberos, LDAP, GnuTLS and SASL (21 shared libraries, ~8 ms of every process start),
// which only `serve --store postgresql://...` needs (README "Start-up"). postgres_store.h's
// functions, as the rest of the program calls them, open the module on first use
// (postgres_store_loader.cpp, core/common/module_loader.h) and call through this table; the module
// defines them for real (postgres_store.cpp). Module and executable come from one build: the ABI
// number only guards against a stray file.

#include <memory>
#include <string>

#include "core/common/status.h"
#include "server/store/postgres_store.h"

namespace flexi::server {

inline constexpr int kPostgresModuleAbi = 2;  // 2: leases and fenced writes in SessionStore

struct PostgresModuleV1 {
  int abi;  // kPostgresModuleAbi
  Expected<std::unique_ptr<SessionStore>> (*open)(const std::string& conninfo, const PostgresStoreOptions& options);
  std::string (*describe)(const std::string& conninfo);
};

}  // namespace flexi::server

/// The entry point the module exports.
extern "C" const flexi::server::PostgresModuleV1* flexi_postgres_store_module();
