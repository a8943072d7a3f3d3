# flexi::protocol — the JSON message schema shared by server and clients, and its C++ codec.
file(GLOB FLEXI_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(flexi_protocol STATIC ${FLEXI_PROTOCOL_SOURCES})
add_library(flexi::protocol ALIAS flexi_protocol)
target_compile_features(flexi_protocol PUBLIC cxx_std_20)
target_include_directories(flexi_protocol PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(flexi_protocol PUBLIC flexi::core nlohmann_json::nlohmann_json PRIVATE flexi_warnings)
target_compile_definitions(flexi_protocol PUBLIC FLEXI_PROTOCOL_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json ${CMAKE_CURRENT_SOURCE_DIR}/README.md
        DESTINATION ${FLEXI_INSTALL_DATADIR}/protocol)
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/schemas ${CMAKE_CURRENT_SOURCE_DIR}/examples
        DESTINATION ${FLEXI_INSTALL_DATADIR}/protocol)
