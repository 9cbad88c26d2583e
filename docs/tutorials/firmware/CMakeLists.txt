# Tutorial 3: a firmware build that takes the generated model and the controller as they are.
cmake_minimum_required(VERSION 3.13)
project(standup_firmware C)
set(STANDUP_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../../.. CACHE PATH "the standup project")
add_subdirectory(${STANDUP_ROOT}/generated generated)                    # target fatip3
add_subdirectory(${STANDUP_ROOT}/hoap3/controller controller)           # target standup_controller
add_executable(firmware main.c)
target_link_libraries(firmware PRIVATE standup_controller fatip3)
target_compile_options(firmware PRIVATE -std=c99 -Wall -Wextra -Werror -pedantic)
