# The HOAP-3 stand-up controller: a static library linking one generated model (any: the controller
# includes its standup_model.h), and its unit tests (for models of as many joints as they are written for).
#   cmake -S hoap3/controller -B build && cmake --build build && ctest --test-dir build
#   cmake -S hoap3/controller -B build4 -DSTANDUP_MODEL=chain4 [-DSTANDUP_GENERATED_DIR=/my/generated]
cmake_minimum_required(VERSION 3.13)
project(standup_controller C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(STANDUP_MODEL fatip3 CACHE STRING "the generated model the controller is built for (a folder of STANDUP_GENERATED_DIR)")
set(STANDUP_GENERATED_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../generated CACHE PATH
    "the folder python -m derive wrote (its CMakeLists.txt makes one library per model)")
if(NOT EXISTS ${STANDUP_GENERATED_DIR}/${STANDUP_MODEL}/standup_model.h)
  message(FATAL_ERROR "STANDUP_MODEL=${STANDUP_MODEL}: no ${STANDUP_GENERATED_DIR}/${STANDUP_MODEL}/standup_model.h; "
                      "generate it with `python -m derive` (--models FILE --out DIR, then -DSTANDUP_GENERATED_DIR=DIR)")
endif()
if(NOT TARGET ${STANDUP_MODEL})
  add_subdirectory(${STANDUP_GENERATED_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
endif()
add_library(standup_controller STATIC standup_controller.c)
target_include_directories(standup_controller PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(standup_controller PUBLIC ${STANDUP_MODEL} -lm)   # -lm: `m` could name a model
target_compile_options(standup_controller PRIVATE -Wall -Wextra -Werror -pedantic)

# The unit tests are written for a range of joint counts (test_common.h's `#if SM_NQ < lo || SM_NQ > hi`,
# read from there: one place); for a model outside it the library is built and the tests are left out.
string(TOUPPER "${STANDUP_MODEL}" _standup_up)
file(STRINGS ${STANDUP_GENERATED_DIR}/${STANDUP_MODEL}/${STANDUP_MODEL}.h _standup_nq_line
     REGEX "^#define ${_standup_up}_NQ [0-9]+$")
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/test_common.h _standup_range_line
     REGEX "^#if SM_NQ < [0-9]+ \\|\\| SM_NQ > [0-9]+$")
if(NOT _standup_nq_line MATCHES " ([0-9]+)$")
  message(FATAL_ERROR "STANDUP_MODEL=${STANDUP_MODEL}: no `#define ${_standup_up}_NQ <n>` in "
                      "${STANDUP_GENERATED_DIR}/${STANDUP_MODEL}/${STANDUP_MODEL}.h; regenerate it with `python -m derive`")
endif()
set(_standup_nq ${CMAKE_MATCH_1})
if(NOT _standup_range_line MATCHES "SM_NQ < ([0-9]+) .* SM_NQ > ([0-9]+)$")
  message(FATAL_ERROR "test_common.h: its `#if SM_NQ < lo || SM_NQ > hi` line (the unit tests' joint range) is not found")
endif()
set(_standup_lo ${CMAKE_MATCH_1})
set(_standup_hi ${CMAKE_MATCH_2})
if(_standup_nq LESS _standup_lo OR _standup_nq GREATER _standup_hi)
  message(STATUS "controller unit tests not built: they are written for models of ${_standup_lo} to "
                 "${_standup_hi} joints, ${STANDUP_MODEL} has ${_standup_nq} (the controller library is built)")
  return()
endif()
enable_testing()
add_executable(test_controller test_controller.c test_watchdogs.c)
target_link_libraries(test_controller PRIVATE standup_controller)
target_compile_options(test_controller PRIVATE -Wall -Wextra -Werror -pedantic)
add_test(NAME controller_unit_${STANDUP_MODEL} COMMAND test_controller)
