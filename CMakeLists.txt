cmake_minimum_required(VERSION 3.18...3.31)
project(reactionless_engine LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)

# nanobind from its pip package
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# Pinocchio, Boost and Eigen headers from the pin / cmeel-boost / cmeel-eigen wheels (header-only use:
# Pinocchio's installed CMake config wants urdfdom_headers, which the wheels lack).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import cmeel, pathlib; print(pathlib.Path(cmeel.__file__).resolve().parents[1] / 'cmeel.prefix')"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CMEEL_PREFIX RESULT_VARIABLE CMEEL_RESULT)
if(NOT CMEEL_RESULT EQUAL 0 OR NOT EXISTS "${CMEEL_PREFIX}/include/pinocchio")
  message(FATAL_ERROR "Pinocchio headers not found under '${CMEEL_PREFIX}': the build needs the 'pin' wheel")
endif()
if(NOT EXISTS "${CMEEL_PREFIX}/include/eigen3/Eigen")
  message(FATAL_ERROR "Eigen headers not found under '${CMEEL_PREFIX}/include/eigen3': the build needs 'cmeel-eigen'")
endif()
if(NOT EXISTS "${CMEEL_PREFIX}/include/proxsuite/proxqp/dense/dense.hpp")
  message(FATAL_ERROR "ProxSuite headers not found under '${CMEEL_PREFIX}/include': the build needs the 'proxsuite' wheel")
endif()
message(STATUS "cmeel prefix: ${CMEEL_PREFIX}")

# What a module built on Pinocchio's headers needs: the wheels' include folders and Boost's limits.
function(use_pinocchio target)
  target_include_directories(${target} SYSTEM PRIVATE "${CMEEL_PREFIX}/include" "${CMEEL_PREFIX}/include/eigen3")
  target_compile_definitions(${target} PRIVATE
    BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
    BOOST_MPL_LIMIT_LIST_SIZE=30
    BOOST_MPL_LIMIT_VECTOR_SIZE=30
    BOOST_FUSION_INVOKE_MAX_ARITY=12
    PINOCCHIO_WITH_HPP_FCL=0)
endfunction()

nanobind_add_module(_engine NB_STATIC cpp/spatial.cpp cpp/qp_solve.cpp)
use_pinocchio(_engine)
target_compile_options(_engine PRIVATE -O3 -Wno-deprecated-declarations)
# REACTIONLESS_NATIVE=ON tunes for this CPU (not for wheels that travel).
option(REACTIONLESS_NATIVE "compile the engine with -march=native" OFF)
if(REACTIONLESS_NATIVE)
  target_compile_options(_engine PRIVATE -march=native)
endif()
install(TARGETS _engine LIBRARY DESTINATION reactionless)

# The code generator (reactionless._codegen, docs/generated.md): Pinocchio on CasADi's SX, from the casadi
# wheel's headers and library. Optional: without casadi the package builds without it and the engine
# runs the generic algorithms.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import casadi, pathlib; print(pathlib.Path(casadi.__file__).parent)"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CASADI_DIR RESULT_VARIABLE CASADI_RESULT ERROR_QUIET)
if(CASADI_RESULT EQUAL 0 AND EXISTS "${CASADI_DIR}/include/casadi/casadi.hpp")
  message(STATUS "casadi: ${CASADI_DIR} (building reactionless._codegen)")
  nanobind_add_module(_codegen NB_STATIC cpp/codegen.cpp)
  use_pinocchio(_codegen)
  target_include_directories(_codegen SYSTEM PRIVATE "${CASADI_DIR}/include")
  # the generator runs once per robot: compiled for a short build, not for speed
  target_compile_options(_codegen PRIVATE -O1 -Wno-deprecated-declarations)
  target_link_libraries(_codegen PRIVATE "${CASADI_DIR}/libcasadi.so")
  # found at run time beside the package, in the casadi wheel's directory
  set_target_properties(_codegen PROPERTIES INSTALL_RPATH "$ORIGIN/../casadi" BUILD_RPATH "${CASADI_DIR}")
  install(TARGETS _codegen LIBRARY DESTINATION reactionless)
else()
  message(STATUS "casadi not found: reactionless._codegen is not built (the engine runs the generic algorithms)")
endif()

# The swing planner's SLSQP callbacks (reactionless._planner): no Pinocchio, compiles in seconds.
nanobind_add_module(_planner NB_STATIC cpp/planner.cpp)
target_compile_options(_planner PRIVATE -O2 -ffp-contract=off)  # each product rounded, as numpy does
install(TARGETS _planner LIBRARY DESTINATION reactionless)
