file(GLOB POSA_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(posa_cli ${POSA_APP_SOURCES})
# The whole library, with its symbols exported: environment plugins
# (posa/env/plugin.hpp) take posa's code from the executable that loads them.
set_target_properties(posa_cli PROPERTIES OUTPUT_NAME posa ENABLE_EXPORTS ON)
target_link_libraries(posa_cli PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,posa>" CLI11::CLI11 posa_warnings)
