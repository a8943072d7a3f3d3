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

# flexi::server_app — the application: session state and edits, the engine per session. No sockets.
add_library(flexi_server_app STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/app/api.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/demo_session.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/http_util.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/multipart.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/zip_writer.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/server_metrics.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_manager.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_socket.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/session_state.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/texture_route.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/texturing_session.cpp)
add_library(flexi::server_app ALIAS flexi_server_app)
target_compile_features(flexi_server_app PUBLIC cxx_std_20)
target_include_directories(flexi_server_app PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_server_app
  PUBLIC flexi::render flexi::protocol flexi::server_store flexi::server_transport PRIVATE ZLIB::ZLIB flexi_warnings)

# flexi::server_store — the durable sessions: the SessionStore interface (assets by content hash,
# append-only session journals, snapshots) and its embedded implementation on SQLite (WAL,
# synchronous=FULL) with assets as files. Stores bytes and JSON strings; knows nothing of meshes
# or HTTP. SQLite and libcrypto (SHA-256) stay private: the interface exposes neither.
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(flexi_server_store STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sha256.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/store/sqlite_store.cpp)
add_library(flexi::server_store ALIAS flexi_server_store)
target_compile_features(flexi_server_store PUBLIC cxx_std_20)
target_include_directories(flexi_server_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_server_store
  PUBLIC flexi::core Threads::Threads
  PRIVATE SQLite::SQLite3 OpenSSL::Crypto flexi_warnings)
