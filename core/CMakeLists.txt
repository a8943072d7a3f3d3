# flexi::core — the texturing engine (geometry, I/O, geodesics, mapping). No network code.
file(GLOB_RECURSE FLEXI_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(flexi_core STATIC ${FLEXI_CORE_SOURCES})
add_library(flexi::core ALIAS flexi_core)
target_compile_features(flexi_core PUBLIC cxx_std_20)
target_include_directories(flexi_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_core
  PUBLIC Eigen3::Eigen
  PRIVATE flexi_warnings nlohmann_json::nlohmann_json draco::draco Cholmod::Cholmod BLAS::BLAS Threads::Threads)
