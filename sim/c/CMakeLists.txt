# The closed loops in C (what sim/c/__init__.py builds through derive.Model.build_shared, for one model):
#   cmake -S sim/c -B build-loops -DMUJOCO_INCLUDE_DIR=$(python -c "import mujoco, os; print(os.path.dirname(mujoco.__file__))")/include
#   cmake --build build-loops            # -DSTANDUP_MODEL=hoap3seg for another model
# sil_loop links the generated model and the controller; mj_loop also needs MuJoCo's headers (not its
# library: mj_step and mj_contactForce come as function pointers) and is skipped without them.
cmake_minimum_required(VERSION 3.13)
project(standup_loops C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(STANDUP_MODEL fatip3 CACHE STRING "the generated model the loops are built for")
set(STANDUP_GENERATED_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../generated CACHE PATH "the folder python -m derive wrote")
set(MUJOCO_INCLUDE_DIR "" CACHE PATH "MuJoCo's include folder (the wheel's mujoco/include)")
set(CONTROLLER_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../hoap3/controller)
if(NOT TARGET ${STANDUP_MODEL})
  add_subdirectory(${STANDUP_GENERATED_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
endif()
set(WARN -Wall -Wextra -Werror -pedantic)

add_library(standup_sil_loop SHARED sil_loop.c ${CONTROLLER_DIR}/standup_controller.c)
target_include_directories(standup_sil_loop PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CONTROLLER_DIR})
target_link_libraries(standup_sil_loop PRIVATE ${STANDUP_MODEL} m)
target_compile_options(standup_sil_loop PRIVATE ${WARN})

if(MUJOCO_INCLUDE_DIR)
  add_library(standup_mj_loop SHARED mj_loop.c ${CONTROLLER_DIR}/standup_controller.c)
  target_include_directories(standup_mj_loop PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CONTROLLER_DIR})
  target_include_directories(standup_mj_loop SYSTEM PRIVATE ${MUJOCO_INCLUDE_DIR})
  target_link_libraries(standup_mj_loop PRIVATE ${STANDUP_MODEL} m)
  target_compile_options(standup_mj_loop PRIVATE ${WARN})
else()
  message(STATUS "MUJOCO_INCLUDE_DIR not set: the MuJoCo loop (mj_loop.c) is not built")
endif()
