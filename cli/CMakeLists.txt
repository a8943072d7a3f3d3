# The `flexistickers` executable.
file(GLOB FLEXI_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(flexistickers ${FLEXI_CLI_SOURCES})
target_link_libraries(flexistickers PRIVATE flexi::render flexi::protocol CLI11::CLI11 flexi_warnings)
set_target_properties(flexistickers PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
