# flexi::server_transport — async HTTP/1.1 + WebSocket on one port (Boost.Beast/Asio): listener,
# per-connection strands, a worker pool for the application's handlers, bounded outbound queues,
# limits, timeouts, graceful shutdown, static files. Knows nothing of the application.
# The only Boost user of the project.
add_library(flexi_server_transport STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/handler.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/http_session.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/server.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/static_files.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/websocket_session.cpp)
add_library(flexi::server_transport ALIAS flexi_server_transport)
target_compile_features(flexi_server_transport PUBLIC cxx_std_20)
target_include_directories(flexi_server_transport PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_server_transport
  PUBLIC flexi::core Boost::system Threads::Threads
  PRIVATE flexi_warnings)
# Asio without the deprecated interfaces (io_context::work, ...).
target_compile_definitions(flexi_server_transport PUBLIC BOOST_ASIO_NO_DEPRECATED)

# flexi::server_app — the application: session state and edits, a texturing engine per session. No sockets.
add_library(flexi_server_app STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/app/api.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/demo_session.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/http_util.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/multipart.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/obj_zip.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/zip_writer.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/server_metrics.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_manager.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_socket.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_state.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_state_json.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/texture_route.cpp)
add_library(flexi::server_app ALIAS flexi_server_app)
target_compile_features(flexi_server_app PUBLIC cxx_std_20)
target_include_directories(flexi_server_app PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_server_app
  PUBLIC flexi::texturing flexi::protocol flexi::server_store flexi::server_transport PRIVATE ZLIB::ZLIB flexi_warnings)

# flexi::server_store — the durable sessions: the SessionStore interface (assets by content hash,
# append-only session journals, snapshots) and its embedded implementation on SQLite (WAL,
# synchronous=FULL) with assets as files, and its shared implementation on PostgreSQL (libpq,
# synchronous_commit=on, assets as bytea) for several nodes. Stores bytes and JSON strings; knows
# nothing of meshes or HTTP. SQLite, libpq and libcrypto (SHA-256) stay private: the interface
# exposes none of them.
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
add_library(flexi_server_store STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/store/postgres_store_loader.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sha256.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sqlite_store.cpp)
add_library(flexi::server_store ALIAS flexi_server_store)
target_compile_features(flexi_server_store PUBLIC cxx_std_20)
target_include_directories(flexi_server_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_server_store
  PUBLIC flexi::core Threads::Threads
  PRIVATE SQLite::SQLite3 OpenSSL::Crypto flexi_warnings)
# libflexi_store_postgres.so — the PostgreSQL store (postgres_store.cpp) with libpq, opened by
# postgres_store_loader.cpp on the first --store postgresql://... (server/store/postgres_module.h):
# libpq's 21 libraries stay out of every other run. Only its entry point is exported.
add_library(flexi_store_postgres MODULE
  ${CMAKE_CURRENT_SOURCE_DIR}/store/postgres_store.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sha256.cpp
  ${PROJECT_SOURCE_DIR}/core/common/status.cpp)
target_compile_features(flexi_store_postgres PRIVATE cxx_std_20)
target_include_directories(flexi_store_postgres PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_store_postgres PRIVATE PkgConfig::LIBPQ OpenSSL::Crypto Threads::Threads flexi_warnings)
set(FLEXI_STORE_POSTGRES_MAP ${CMAKE_CURRENT_SOURCE_DIR}/store/postgres_module.map)
target_link_options(flexi_store_postgres PRIVATE LINKER:-z,defs LINKER:--version-script=${FLEXI_STORE_POSTGRES_MAP})
set_target_properties(flexi_store_postgres PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY ${FLEXI_MODULE_OUTPUT_DIR} LINK_DEPENDS ${FLEXI_STORE_POSTGRES_MAP}
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
add_dependencies(flexi_server_store flexi_store_postgres)
install(TARGETS flexi_store_postgres LIBRARY DESTINATION ${FLEXI_INSTALL_MODULEDIR})
