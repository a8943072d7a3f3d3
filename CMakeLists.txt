cmake_minimum_required(VERSION 3.22)
project(FlexiStickers VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

set(FLEXI_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(FLEXI_TOP_LEVEL ON)
endif()
option(FLEXI_BUILD_TESTS "Build the unit and integration tests" ${FLEXI_TOP_LEVEL})
option(FLEXI_BUILD_BENCH "Build the Google Benchmark suites" ${FLEXI_TOP_LEVEL})

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(draco REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
# Boost.Beast/Asio for the server transport only (Boost.System is header-only since 1.69; the
# component is still requested so that the Boost::system target exists).
find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(Cholmod REQUIRED)
set(BLA_VENDOR OpenBLAS)
find_package(BLAS REQUIRED)
find_package(TBB REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
# Debian's OpenImageIOConfig.cmake references files that are not installed; its .pc file is right.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
# The EGL render backend is built when EGL and libOpenGL (GLVND) are present; the CPU backend always.
set(OpenGL_GL_PREFERENCE GLVND)
find_package(OpenGL COMPONENTS OpenGL EGL)
option(FLEXI_ENABLE_EGL "Build the EGL render backend when EGL and libOpenGL are found" ON)
set(FLEXI_WITH_EGL OFF)
if(FLEXI_ENABLE_EGL AND OpenGL_OpenGL_FOUND AND OpenGL_EGL_FOUND)
  set(FLEXI_WITH_EGL ON)
endif()
message(STATUS "FlexiStickers: EGL render backend ${FLEXI_WITH_EGL}")

# Warnings for our own targets only (never global flags).
add_library(flexi_warnings INTERFACE)
target_compile_options(flexi_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter)

include(GNUInstallDirs)
# Where `cmake --install` puts the data files; `flexistickers serve` finds them relative to its own
# executable (<prefix>/bin/../share/flexistickers), so an install works wherever its prefix is.
set(FLEXI_INSTALL_DATADIR ${CMAKE_INSTALL_DATADIR}/flexistickers)
# Where the modules opened on first use go (libflexi_image_oiio.so, libflexi_render_egl.so:
# core/common/module_loader.h); the executable finds them relative to itself, like the data files.
set(FLEXI_INSTALL_MODULEDIR ${CMAKE_INSTALL_LIBDIR}/flexistickers)
# ... and where they are built (core/ and server/ add theirs): <build>/lib/flexistickers.
set(FLEXI_MODULE_OUTPUT_DIR ${PROJECT_BINARY_DIR}/lib/flexistickers)

add_subdirectory(core)
add_subdirectory(protocol)
add_subdirectory(server)
add_subdirectory(cli)

if(FLEXI_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FLEXI_BUILD_BENCH)
  add_subdirectory(bench)
endif()
# The EGL backend's own tests and benchmark use its internals (EglContext, the GL helpers), so they
# link libflexi_render_egl.so; everything else reaches it through createRenderer() only.
if(FLEXI_WITH_EGL)
  foreach(target flexi_core_tests egl_render_bench)
    if(TARGET ${target})
      target_link_libraries(${target} PRIVATE flexi::render_egl)
    endif()
  endforeach()
endif()

# ---- Installing and packaging ------------------------------------------------------------------
# The executable (cli/), its modules (core/: lib/flexistickers/*.so), the protocol's schemas,
# examples and OpenAPI (protocol/), and the browser editor's built files: web_client/dist, made by
# `npm run --prefix web_client build` before the build (tools/build.sh's callers do it); skipped
# with a message when it has not been built.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/web_client/dist/ DESTINATION ${FLEXI_INSTALL_DATADIR}/web OPTIONAL)
install(CODE "if(NOT EXISTS \"${PROJECT_SOURCE_DIR}/web_client/dist/index.html\")
  message(WARNING \"web_client/dist is not built (npm run --prefix web_client build): the install has no browser editor\")
endif()")

# A Debian package: `cpack --config build/CPackConfig.cmake -G DEB` (tools/package.sh). Its runtime
# dependencies come from the shared libraries the executable and its modules link (dpkg-shlibdeps
# reads every ELF file of the package).
set(CPACK_PACKAGE_NAME flexistickers)
set(CPACK_PACKAGE_VENDOR "FlexiStickers")
set(CPACK_PACKAGE_CONTACT "FlexiStickers developers <flexistickers@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Texturing 3D models from casual photographs (server, CLI and browser editor)")
set(CPACK_PACKAGE_HOMEPAGE_URL "https://github.com/flexistickers/flexistickers")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_GENERATOR DEB)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# The EGL backend loads Mesa's driver at run time (no link dependency); without it `auto` paints on
# the CPU backend.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libegl-mesa0, libgl1-mesa-dri")
set(CPACK_STRIP_FILES ON)
include(CPack)
