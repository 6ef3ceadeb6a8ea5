# The posa Python package: the _posa extension (pybind11) beside the pure
# Python modules, assembled in <build>/python/posa so that
# PYTHONPATH=<build>/python imports it; setup.py builds the same target.
file(GLOB POSA_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# No link-time optimisation (pybind11 adds it in Release): it makes the
# link serial and slow and the bindings are not where time goes.
pybind11_add_module(_posa MODULE NO_EXTRAS ${POSA_PYTHON_SOURCES})
set_target_properties(_posa PROPERTIES CXX_VISIBILITY_PRESET hidden)
# The whole library, its symbols visible: environment plugins loaded into
# Python take posa's code from this module (posa/__init__.py imports it
# with RTLD_GLOBAL).
target_link_libraries(_posa PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,posa>" posa_warnings)
set(POSA_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/posa)
set_target_properties(_posa PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${POSA_PYTHON_PACKAGE_DIR})
file(GLOB POSA_PYTHON_MODULES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/posa/*.py)
# The package carries posa's models (posa/__init__.py points
# POSA_MODEL_DIR at them unless it is set) and the posa executable (for
# posa.variance and posa.compare; a link to the build's here).
add_custom_target(posa_python_modules ALL
  COMMAND ${CMAKE_COMMAND} -E make_directory ${POSA_PYTHON_PACKAGE_DIR}
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${POSA_PYTHON_MODULES} ${POSA_PYTHON_PACKAGE_DIR}
  COMMAND ${CMAKE_COMMAND} -E copy_directory ${PROJECT_SOURCE_DIR}/models
          ${POSA_PYTHON_PACKAGE_DIR}/share/posa/models
  COMMAND ${CMAKE_COMMAND} -E make_directory ${POSA_PYTHON_PACKAGE_DIR}/bin
  COMMAND ${CMAKE_COMMAND} -E create_symlink $<TARGET_FILE:posa_cli> ${POSA_PYTHON_PACKAGE_DIR}/bin/posa
  DEPENDS ${POSA_PYTHON_MODULES}
  COMMENT "Assembling the posa Python package")
add_dependencies(posa_python_modules posa_cli)
add_dependencies(_posa posa_python_modules)

if(POSA_BUILD_TESTS)
  add_test(NAME python.pytest
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests
           WORKING_DIRECTORY ${PROJECT_BINARY_DIR})
  set_tests_properties(python.pytest PROPERTIES TIMEOUT 900 ENVIRONMENT
    "PYTHONPATH=${PROJECT_BINARY_DIR}/python;POSA_CLI=$<TARGET_FILE:posa_cli>;POSA_TEST_PLUGIN_DIR=$<TARGET_FILE_DIR:posa_test_broken_env>")

  # pip install --no-build-isolation . into a fresh virtual environment,
  # reusing this build (POSA_BUILD_DIR), then posa imported from there.
  add_test(NAME python.pip_install
           COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/test-pip-install.sh ${PROJECT_BINARY_DIR}
                   ${Python3_EXECUTABLE})
  set_tests_properties(python.pip_install PROPERTIES TIMEOUT 900 RUN_SERIAL ON)
endif()
