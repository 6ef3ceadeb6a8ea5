# cmake --install: the headers, the library, the posa executable, the
# models and a CMake package (find_package(posa CONFIG) -> posa::posa, and
# posa::plugin for environment plugins); cpack -G DEB packs the same.
include(CMakePackageConfigHelpers)

set(POSA_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/posa)

install(TARGETS posa posa_headers posa_abi EXPORT posaTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS posa_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${PROJECT_BINARY_DIR}/generated/posa/version.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/posa)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/posa/models)
install(EXPORT posaTargets NAMESPACE posa:: DESTINATION ${POSA_CMAKE_DIR})

set(POSA_MODELS_INSTALL_DIR ${CMAKE_INSTALL_DATADIR}/posa/models)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/posaConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/posaConfig.cmake INSTALL_DESTINATION ${POSA_CMAKE_DIR}
                              PATH_VARS POSA_MODELS_INSTALL_DIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/posaConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/posaConfig.cmake ${PROJECT_BINARY_DIR}/posaConfigVersion.cmake
              ${PROJECT_SOURCE_DIR}/cmake/posa_package_models.cpp
        DESTINATION ${POSA_CMAKE_DIR})

# A Debian package that depends on Debian's packages of what posa's
# headers and library need.
set(CPACK_PACKAGE_NAME posa)
set(CPACK_PACKAGE_CONTACT "posa developers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "reinforcement learning in high-dimensional continuous action spaces (ASDG on PPO)")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libmujoco-dev, libeigen3-dev, nlohmann-json3-dev")
if(POSA_HAVE_MPI)
  string(APPEND CPACK_DEBIAN_PACKAGE_DEPENDS ", libopenmpi-dev")
endif()
# posa record opens GL at run time and runs ffmpeg: wanted, not required.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "ffmpeg, libegl1, libegl-mesa0, libgl1, libopengl0, libosmesa6")
include(CPack)
