# flexi::server_transport — async HTTP/1.1 + WebSocket on one port (Boost.Beast/Asio): listener,
# per-connection strands, a worker pool for the application's handlers, bounded outbound queues,
# limits, timeouts, graceful shutdown, static files. Knows nothing of the application.
# The only Boost user of the project.
add_library(flexi_server_transport STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/handler.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/server.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/transport/static_files.cpp)
add_library(flexi::server_transport ALIAS flexi_server_transport)
target_compile_features(flexi_server_transport PUBLIC cxx_std_20)
target_include_directories(flexi_server_transport PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_server_transport
  PUBLIC flexi::core Boost::system Threads::Threads
  PRIVATE flexi_warnings)
# Asio without the deprecated interfaces (io_context::work, ...).
target_compile_definitions(flexi_server_transport PUBLIC BOOST_ASIO_NO_DEPRECATED)
