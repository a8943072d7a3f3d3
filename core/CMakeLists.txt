# flexi::core — the texturing engine (geometry, I/O, geodesics, mapping, atlas, painting, the CPU
# render backend). No network code, no GL, no OpenImageIO: image reading and encoding go through
# the image module below, opened on first use (core/image/image_codec.h).
file(GLOB_RECURSE FLEXI_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER FLEXI_CORE_SOURCES EXCLUDE REGEX "/render/egl/")
list(FILTER FLEXI_CORE_SOURCES EXCLUDE REGEX "/image/oiio/")
list(FILTER FLEXI_CORE_SOURCES EXCLUDE REGEX "/render/create_renderer\\.cpp$")
list(FILTER FLEXI_CORE_SOURCES EXCLUDE REGEX "/texturing/")
add_library(flexi_core STATIC ${FLEXI_CORE_SOURCES})
add_library(flexi::core ALIAS flexi_core)
target_compile_features(flexi_core PUBLIC cxx_std_20)
target_include_directories(flexi_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_core
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE flexi_warnings draco::draco Cholmod::Cholmod BLAS::BLAS Threads::Threads
          TBB::tbb ${CMAKE_DL_LIBS})

# ---- Modules opened on first use (core/common/module_loader.h) ----------------------------------
# Built into <build>/lib/flexistickers and installed into <prefix>/${FLEXI_INSTALL_MODULEDIR};
# the loader finds them relative to the running executable, in either tree.
file(RELATIVE_PATH FLEXI_MODULEDIR_FROM_BINDIR ${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}
     ${CMAKE_INSTALL_PREFIX}/${FLEXI_INSTALL_MODULEDIR})
set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/common/module_loader.cpp APPEND PROPERTY
             COMPILE_DEFINITIONS FLEXI_MODULEDIR_FROM_BINDIR="${FLEXI_MODULEDIR_FROM_BINDIR}")
# A module cannot link the static, non-PIC flexi_core: it compiles in the few core files it needs
# (Status, the magic numbers) and resolves everything at link time (-z defs), so that dlopen
# cannot fail on a symbol only the executable has.

# libflexi_image_oiio.so — image_io.h's reading and encoding on OpenImageIO. Only its entry point
# is exported (oiio_module.map), so its copies of core code never meet the executable's.
add_library(flexi_image_oiio MODULE
  ${CMAKE_CURRENT_SOURCE_DIR}/image/oiio/oiio_image_codec.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/image/image_magic.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/common/status.cpp)
target_compile_features(flexi_image_oiio PRIVATE cxx_std_20)
target_include_directories(flexi_image_oiio PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_image_oiio PRIVATE flexi_warnings PkgConfig::OIIO)
set(FLEXI_IMAGE_OIIO_MAP ${CMAKE_CURRENT_SOURCE_DIR}/image/oiio/oiio_module.map)
target_link_options(flexi_image_oiio PRIVATE LINKER:-z,defs LINKER:--version-script=${FLEXI_IMAGE_OIIO_MAP})
set_target_properties(flexi_image_oiio PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY ${FLEXI_MODULE_OUTPUT_DIR} LINK_DEPENDS ${FLEXI_IMAGE_OIIO_MAP}
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
# Built whenever the core is: every user of image_io.h needs it at run time.
add_dependencies(flexi_core flexi_image_oiio)
install(TARGETS flexi_image_oiio LIBRARY DESTINATION ${FLEXI_INSTALL_MODULEDIR})

# flexi::render_egl — the OpenGL 4.5 backend through EGL; the only target that touches EGL/GL. A
# shared library (libflexi_render_egl.so): createRenderer() opens it on first use, and its own
# tests and benchmark, which use its internals, link it (the same file, so one copy in a process).
if(FLEXI_WITH_EGL)
  file(GLOB_RECURSE FLEXI_EGL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/render/egl/*.cpp)
  add_library(flexi_render_egl SHARED ${FLEXI_EGL_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/common/status.cpp)
  add_library(flexi::render_egl ALIAS flexi_render_egl)
  target_compile_features(flexi_render_egl PUBLIC cxx_std_20)
  target_include_directories(flexi_render_egl PUBLIC ${PROJECT_SOURCE_DIR})
  # GL and EGL are public: its headers (egl_context.h, gl_util.h) expose them to its tests.
  target_link_libraries(flexi_render_egl PUBLIC Eigen3::Eigen OpenGL::OpenGL OpenGL::EGL PRIVATE flexi_warnings)
  target_link_options(flexi_render_egl PRIVATE LINKER:-z,defs)
  set_target_properties(flexi_render_egl PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${FLEXI_MODULE_OUTPUT_DIR})
  install(TARGETS flexi_render_egl LIBRARY DESTINATION ${FLEXI_INSTALL_MODULEDIR})
endif()

# flexi::render — createRenderer(): picks a backend (EGL when a context can be made, else CPU).
# It does not link the EGL backend: it opens libflexi_render_egl.so when it first needs it.
add_library(flexi_render STATIC ${CMAKE_CURRENT_SOURCE_DIR}/render/create_renderer.cpp)
add_library(flexi::render ALIAS flexi_render)
target_link_libraries(flexi_render PUBLIC flexi_core PRIVATE flexi_warnings)
if(FLEXI_WITH_EGL)
  add_dependencies(flexi_render flexi_render_egl)
  target_compile_definitions(flexi_render PUBLIC FLEXI_WITH_EGL=1)
endif()

# flexi::texturing — the one texturing pipeline (core/texturing/texturing_engine.h) the CLI, the
# one-shot REST route and the server's sessions run; above the renderer it creates.
file(GLOB FLEXI_TEXTURING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/texturing/*.cpp)
add_library(flexi_texturing STATIC ${FLEXI_TEXTURING_SOURCES})
add_library(flexi::texturing ALIAS flexi_texturing)
target_link_libraries(flexi_texturing PUBLIC flexi_render PRIVATE flexi_warnings)
