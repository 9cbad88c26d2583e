# The HOAP-3 stand-up controller: a static library linking the generated fatip3 model.
#   cmake -S hoap3/controller -B build && cmake --build build && ctest --test-dir build
cmake_minimum_required(VERSION 3.13)
project(standup_controller C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
if(NOT TARGET fatip3)
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../../generated ${CMAKE_CURRENT_BINARY_DIR}/generated)
endif()
add_library(standup_controller STATIC standup_controller.c)
target_include_directories(standup_controller PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(standup_controller PUBLIC fatip3 m)
target_compile_options(standup_controller PRIVATE -Wall -Wextra -Werror -pedantic)

enable_testing()
add_executable(test_controller test_controller.c test_watchdogs.c)
target_link_libraries(test_controller PRIVATE standup_controller)
target_compile_options(test_controller PRIVATE -Wall -Wextra -Werror -pedantic)
add_test(NAME controller_unit COMMAND test_controller)
