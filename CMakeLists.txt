cmake_minimum_required(VERSION 3.18)
project(navfusion LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(NAVFUSION_NATIVE "Optimise for the build machine (-march=native); never for wheels" OFF)
option(NAVFUSION_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)

find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# Eigen comes from the PyPI build requirement cmeel-eigen: no system package needed.
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${cmeel_prefix}")
find_package(Eigen3 CONFIG REQUIRED)

# The core: a plain C++17 library without Python.
add_library(navfusion_core STATIC csrc/point_map.cpp)
target_include_directories(navfusion_core PUBLIC csrc)
target_link_libraries(navfusion_core PUBLIC Eigen3::Eigen)

set(nf_opt "$<$<CONFIG:Release>:-O3>")
# -ffp-contract=off: no FMA contraction, so float32 distances match numpy bit for bit.
target_compile_options(navfusion_core PRIVATE ${nf_opt} -Wall -Wextra -ffp-contract=off)
if(NAVFUSION_NATIVE)
  target_compile_options(navfusion_core PRIVATE -march=native)
endif()
if(NAVFUSION_SANITIZE)
  set(nf_san -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_compile_options(navfusion_core PUBLIC ${nf_san} -O1 -g)
  target_link_options(navfusion_core PUBLIC ${nf_san})
endif()

pybind11_add_module(_fusion MODULE csrc/bindings.cpp)
target_link_libraries(_fusion PRIVATE navfusion_core)
target_compile_options(_fusion PRIVATE ${nf_opt})
install(TARGETS _fusion LIBRARY DESTINATION navfusion)

# The simulated camera's helpers: the CPU rasteriser (navfusion.sim.render.RasterRenderer) and
# the semantic predictor's frame segmentation.
pybind11_add_module(_render MODULE csrc/raster.cpp csrc/segments.cpp csrc/render_bindings.cpp)
target_include_directories(_render PRIVATE csrc)
target_compile_options(_render PRIVATE ${nf_opt} -Wall -Wextra)
if(NAVFUSION_NATIVE)
  target_compile_options(_render PRIVATE -march=native)
endif()
install(TARGETS _render LIBRARY DESTINATION navfusion)

# Grid Fast Marching for the agent's planner (navfusion.fmm).
pybind11_add_module(_fmm MODULE csrc/fmm.cpp csrc/fmm_bindings.cpp)
target_include_directories(_fmm PRIVATE csrc)
target_compile_options(_fmm PRIVATE ${nf_opt} -Wall -Wextra)
install(TARGETS _fmm LIBRARY DESTINATION navfusion)

# The 2D semantic map's kernels: the view-fan fill and one frame's update (navfusion.mapping).
pybind11_add_module(_mapping MODULE csrc/fan_fill.cpp csrc/map_update.cpp csrc/mapping_bindings.cpp)
target_include_directories(_mapping PRIVATE csrc)
# -ffp-contract=off: the map update computes in numpy's float operations, bit for bit.
target_compile_options(_mapping PRIVATE ${nf_opt} -Wall -Wextra -ffp-contract=off)
install(TARGETS _mapping LIBRARY DESTINATION navfusion)
if(NAVFUSION_SANITIZE)
  foreach(t _render _fmm _mapping)
    target_compile_options(${t} PRIVATE ${nf_san} -O1 -g)
    target_link_options(${t} PRIVATE ${nf_san})
  endforeach()
endif()

# The Hydra configs (repository conf/) travel inside the wheel as navfusion/conf.
install(DIRECTORY conf/ DESTINATION navfusion/conf)
