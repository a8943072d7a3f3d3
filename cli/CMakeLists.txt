# The `flexistickers` executable.
file(GLOB FLEXI_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(flexistickers ${FLEXI_CLI_SOURCES})
target_link_libraries(flexistickers PRIVATE flexi::texturing flexi::protocol flexi::server_app CLI11::CLI11 flexi_warnings)
# The web client's built files (served when --web is not given and the folder exists).
target_compile_definitions(flexistickers PRIVATE FLEXI_WEB_CLIENT_DIR="${PROJECT_SOURCE_DIR}/web_client/dist")
set_target_properties(flexistickers PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_compile_definitions(flexistickers PRIVATE FLEXI_INSTALL_DATADIR_RELATIVE="${FLEXI_INSTALL_DATADIR}"
                                                  FLEXI_INSTALL_BINDIR_RELATIVE="${CMAKE_INSTALL_BINDIR}")
install(TARGETS flexistickers RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
