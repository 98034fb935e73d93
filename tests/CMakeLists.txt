find_package(GTest REQUIRED)
include(GoogleTest)

# Tests that read ../shared/data find it through this definition and skip
# with a reason where it is absent.
get_filename_component(SFM_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" ABSOLUTE)

function(sfm_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE sfmlearner GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    SFM_SHARED_DIR="${SFM_SHARED_DIR}"
    SFM_CLI="$<TARGET_FILE:sfmlearner_cli>"
    SFM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  sfm_target_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()

sfm_test(geometry_test geometry/transforms_test.cc geometry/warp_test.cc)
sfm_test(models_test models/models_test.cc)
sfm_test(losses_test losses/loss_test.cc)
sfm_test(kitti_test sfmlearner/kitti_test.cc)
sfm_test(cli_test tools/cli_test.cc)
