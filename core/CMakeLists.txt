# flexi::core — the texturing engine (geometry, I/O, geodesics, mapping, atlas, painting, the CPU
# render backend). No network code, no GL.
file(GLOB_RECURSE FLEXI_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER FLEXI_CORE_SOURCES EXCLUDE REGEX "/render/egl/")
list(FILTER FLEXI_CORE_SOURCES EXCLUDE REGEX "/render/create_renderer\\.cpp$")
add_library(flexi_core STATIC ${FLEXI_CORE_SOURCES})
add_library(flexi::core ALIAS flexi_core)
target_compile_features(flexi_core PUBLIC cxx_std_20)
target_include_directories(flexi_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_core
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE flexi_warnings draco::draco Cholmod::Cholmod BLAS::BLAS Threads::Threads
          TBB::tbb PkgConfig::OIIO)

# flexi::render_egl — the OpenGL 4.5 backend through EGL; the only target that touches EGL/GL.
if(FLEXI_WITH_EGL)
  file(GLOB_RECURSE FLEXI_EGL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/render/egl/*.cpp)
  add_library(flexi_render_egl STATIC ${FLEXI_EGL_SOURCES})
  add_library(flexi::render_egl ALIAS flexi_render_egl)
  target_link_libraries(flexi_render_egl PUBLIC flexi_core PRIVATE flexi_warnings OpenGL::OpenGL OpenGL::EGL)
endif()

# flexi::render — createRenderer(): picks a backend (EGL when a context can be made, else CPU).
add_library(flexi_render STATIC ${CMAKE_CURRENT_SOURCE_DIR}/render/create_renderer.cpp)
add_library(flexi::render ALIAS flexi_render)
target_link_libraries(flexi_render PUBLIC flexi_core PRIVATE flexi_warnings)
if(FLEXI_WITH_EGL)
  target_link_libraries(flexi_render PUBLIC flexi_render_egl)
  target_compile_definitions(flexi_render PUBLIC FLEXI_WITH_EGL=1)
endif()
