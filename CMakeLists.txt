cmake_minimum_required(VERSION 3.18)
project(sfmlearner VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SFM_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SFM_BUILD_APP "Build the sfmlearner library and executable (needs OpenCV, Eigen, yaml-cpp, spdlog)" ON)
option(SFM_USE_PCH "Precompile the LibTorch headers (much faster builds)" ON)
# A separate build folder for checking: scripts/sanitize.sh configures one
# with clang, SFM_SANITIZE=address,undefined and SFM_FUZZ=ON.
set(SFM_SANITIZE "" CACHE STRING "Sanitizers for every target (e.g. address,undefined); empty: none")
option(SFM_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only)" OFF)
if(SFM_SANITIZE)
  # Every finding is fatal, so a test or fuzz run that trips one fails.
  add_compile_options(-fsanitize=${SFM_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${SFM_SANITIZE})
endif()
if(SFM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SFM_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage feedback from the library code the fuzz targets call into.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# LibTorch: Debian's libtorch-dev ships TorchConfig.cmake; a CUDA libtorch is
# found the same way through CMAKE_PREFIX_PATH / Torch_DIR.
find_package(Torch REQUIRED)

# Warnings on for our code; LibTorch headers are included as system headers so
# their own warnings do not drown ours.
function(sfm_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  get_target_property(_type ${target} TYPE)
  if(_type STREQUAL "EXECUTABLE")
    # The shared PCH is built as -fPIC; executables use the same flag (PIC
    # objects link into PIE executables) so the PCH stays valid for them.
    set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE OFF)
    target_compile_options(${target} PRIVATE -fPIC)
  endif()
  if(SFM_USE_PCH AND NOT _type STREQUAL "INTERFACE_LIBRARY")
    target_precompile_headers(${target} REUSE_FROM sfm_pch)
  endif()
endfunction()

# One precompiled <torch/torch.h> shared by every target: parsing LibTorch's
# headers dominates compile time otherwise (about 20 s per file on 2 cores).
add_library(sfm_pch OBJECT cmake/pch.cc)
target_link_libraries(sfm_pch PRIVATE torch)
target_compile_options(sfm_pch PRIVATE -Wall -Wextra)
if(SFM_USE_PCH)
  target_precompile_headers(sfm_pch PRIVATE <torch/torch.h>)
endif()

add_subdirectory(geometry)
add_subdirectory(models)
add_subdirectory(losses)
if(SFM_BUILD_APP)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio video)
  find_package(Eigen3 REQUIRED NO_MODULE)
  find_package(yaml-cpp REQUIRED)
  find_package(spdlog REQUIRED)
  find_package(CLI11 CONFIG QUIET)  # header-only; Debian's libcli11-dev
  # libmatio (Debian's libmatio-dev) reads Make3D's MATLAB laser files.
  find_library(SFM_MATIO_LIB matio REQUIRED)
  find_path(SFM_MATIO_INCLUDE matio.h REQUIRED)
  add_subdirectory(sfmlearner)
  add_subdirectory(tools)
endif()

# cmake --install: libraries, headers, the executable, configs and a CMake
# package, so another project's find_package(sfmlearner) +
# target_link_libraries(app sfmlearner::sfmlearner) works.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(SFM_INSTALL_TARGETS sfm_geometry sfm_models sfm_losses)
if(SFM_BUILD_APP)
  list(APPEND SFM_INSTALL_TARGETS ${SFM_STAGES} sfmlearner)
  install(TARGETS sfmlearner_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY configs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/sfmlearner/configs)
endif()
install(TARGETS ${SFM_INSTALL_TARGETS} EXPORT sfmlearnerTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
foreach(dir geometry models losses sfmlearner)
  install(DIRECTORY ${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/${dir} FILES_MATCHING PATTERN "*.h")
endforeach()
set(SFM_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/sfmlearner)
install(EXPORT sfmlearnerTargets NAMESPACE sfmlearner:: DESTINATION ${SFM_CMAKE_DIR})
configure_package_config_file(cmake/sfmlearnerConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/sfmlearnerConfig.cmake
                              INSTALL_DESTINATION ${SFM_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/sfmlearnerConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/sfmlearnerConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/sfmlearnerConfigVersion.cmake
        DESTINATION ${SFM_CMAKE_DIR})

if(SFM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
