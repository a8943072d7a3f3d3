find_package(benchmark REQUIRED)
file(GLOB FLEXI_BENCHES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${FLEXI_BENCHES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE flexi::render benchmark::benchmark flexi_warnings)
  # The server's benchmarks (server_*_bench.cpp) run its transport over loopback.
  if(name MATCHES "^server_")
    target_link_libraries(${name} PRIVATE flexi::server_transport)
  endif()
  # The sessions' benchmarks (session_*_bench.cpp) run the application and its store.
  if(name MATCHES "^session_")
    target_link_libraries(${name} PRIVATE flexi::server_app)
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endforeach()

# Scripted load clients (not Google Benchmark): the server end to end over loopback.
add_executable(edit_latency_load ${CMAKE_CURRENT_SOURCE_DIR}/edit_latency_load.cpp)
target_link_libraries(edit_latency_load PRIVATE flexi::server_app flexi_warnings)
set_target_properties(edit_latency_load PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
