# safe_traj._core: the compiled control tick (C++17, nanobind), built by scikit-build-core.
#
# It compiles against the headers and links the shared libraries of the *wheels* pip installs
# (pin, coal, proxsuite + cmeel-eigen, cmeel-urdfdom-headers), pinned in pyproject.toml to the
# runtime versions so the ABI matches. No -march=native: Eigen objects cross into the wheels'
# libraries, which are built for baseline x86-64; other alignment/vector flags break their ABI.
cmake_minimum_required(VERSION 3.18)
project(safe_traj_core LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)

execute_process(COMMAND "${Python_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/cmake/cmeel_prefixes.py"
                        libpinocchio libcoal proxsuite cmeel-eigen cmeel-urdfdom-headers cmeel-boost cmeel-urdfdom cmeel-qhull
                OUTPUT_VARIABLE CMEEL_PREFIXES COMMAND_ERROR_IS_FATAL ANY)
message(STATUS "safe_traj: cmeel prefixes: ${CMEEL_PREFIXES}")

set(CORE_INCLUDES "")
set(CORE_LIBDIRS "")
foreach(p IN LISTS CMEEL_PREFIXES)
  list(APPEND CORE_INCLUDES "${p}/include")
  foreach(sub eigen3 urdfdom urdfdom_headers)
    if(EXISTS "${p}/include/${sub}")
      list(APPEND CORE_INCLUDES "${p}/include/${sub}")
    endif()
  endforeach()
  list(APPEND CORE_LIBDIRS "${p}/lib")
endforeach()

# never trust a cached path: pip's isolated build environment is a new folder every build
function(find_wheel_lib var name)
  unset(${var} CACHE)
  find_library(${var} NAMES ${name} PATHS ${CORE_LIBDIRS} NO_DEFAULT_PATH REQUIRED)
endfunction()
find_wheel_lib(LIB_PIN_DEFAULT pinocchio_default)
find_wheel_lib(LIB_PIN_PARSERS pinocchio_parsers)
find_wheel_lib(LIB_COAL coal)
find_wheel_lib(LIB_URDF_MODEL urdfdom_model)
# Qhull's reentrant C library (cmeel-qhull, a dependency of coal): the Ragaglia sweeps' hulls
find_wheel_lib(LIB_QHULL_R qhull_r)

# DAQP 0.11.0 (MIT, vendored C sources): certifies (in)feasibility when ProxQP fails
file(GLOB DAQP_SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/src/daqp/src/*.c")
set_source_files_properties(${DAQP_SOURCES} PROPERTIES COMPILE_OPTIONS "-w")

nanobind_add_module(_core NB_STATIC NOMINSIZE src/core.cpp src/tick.cpp src/verify.cpp ${DAQP_SOURCES})
target_include_directories(_core SYSTEM PRIVATE ${CORE_INCLUDES})
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src" "${CMAKE_CURRENT_SOURCE_DIR}/src/daqp/include")
# the definitions the wheels' CMake targets export (pinocchio_parsers, coal)
target_compile_definitions(_core PRIVATE
  PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION PINOCCHIO_WITH_URDFDOM
  PINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3 PINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0
  PINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0
  BOOST_MPL_LIMIT_LIST_SIZE=30 BOOST_MPL_LIMIT_VECTOR_SIZE=30 BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  BOOST_FUSION_INVOKE_MAX_ARITY=12
  COAL_BACKWARD_COMPATIBILITY_WITH_HPP_FCL COAL_HAS_OCTOMAP COAL_HAVE_OCTOMAP
  OCTOMAP_MAJOR_VERSION=1 OCTOMAP_MINOR_VERSION=10 OCTOMAP_PATCH_VERSION=0
  SAFE_TRAJ_VERSION="${SKBUILD_PROJECT_VERSION}")
target_compile_options(_core PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-ffp-contract=off> -Wall -Wno-unused-parameter -Wno-deprecated-declarations)
target_link_libraries(_core PRIVATE ${LIB_PIN_DEFAULT} ${LIB_PIN_PARSERS} ${LIB_COAL} ${LIB_URDF_MODEL} ${LIB_QHULL_R})
# Installed next to the wheels' libraries: site-packages/safe_traj/_core*.so -> site-packages/cmeel.prefix/lib
set_target_properties(_core PROPERTIES
  BUILD_WITH_INSTALL_RPATH ON
  INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib"
  SKIP_BUILD_RPATH ON)
install(TARGETS _core LIBRARY DESTINATION safe_traj)
target_sources(_core PRIVATE src/human/bind_human.cpp)
# the simulator's ground truth and independent row re-check (safe_traj/sim/truth.py)
target_sources(_core PRIVATE src/sim_check.cpp)
