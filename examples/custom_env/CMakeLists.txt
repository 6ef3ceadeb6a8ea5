# A task posa does not ship, trained with an installed posa two ways:
#   train_reacher         a program linking posa::posa (train.cpp)
#   reacher_plugin        a plugin for `posa train --env-plugin`
# Configure with -DCMAKE_PREFIX_PATH=<posa's install prefix>.
cmake_minimum_required(VERSION 3.25)
project(posa_custom_env LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(posa 0.1 CONFIG REQUIRED)

add_executable(train_reacher train.cpp reacher.cpp)
target_link_libraries(train_reacher PRIVATE posa::posa)

posa_add_env_plugin(reacher_plugin plugin.cpp reacher.cpp)
