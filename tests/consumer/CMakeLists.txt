# A user's own project built against an installed sfmlearner (the install test
# configures it with CMAKE_PREFIX_PATH pointing at the install prefix).
cmake_minimum_required(VERSION 3.18)
project(sfm_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(sfmlearner REQUIRED)
add_executable(depth_of depth_of.cc)
# The inference stage alone: predictors and export need no training code.
target_link_libraries(depth_of PRIVATE sfmlearner::sfm_deploy)
