find_package(GTest REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)  # header-only; reference rotations in geometry tests
include(GoogleTest)

# Tests that read ../shared/data find it through this definition and skip
# with a reason where it is absent.
get_filename_component(SFM_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" ABSOLUTE)

# One intra-op thread per test: the suite runs `ctest -j 2` on two cores, and two
# processes of two OpenMP threads each (libgomp spins while it waits) ran a
# training step 4 x slower than one thread each (docs/EXPERIMENTS.md E247). A
# test that wants more passes --threads.
set(SFM_TEST_ENV "OMP_NUM_THREADS=1")

# sfm_test(name LIBS libs... SOURCES files... [TIMEOUT seconds] [COST n])
# COST orders a parallel run (higher first), so the long tests start at once
# and the short ones fill the other core beside them.
function(sfm_test name)
  cmake_parse_arguments(T "" "TIMEOUT;COST" "LIBS;SOURCES" ${ARGN})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 900)
  endif()
  if(NOT T_COST)
    set(T_COST 0)
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} Eigen3::Eigen GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    SFM_SHARED_DIR="${SFM_SHARED_DIR}"
    SFM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SFM_BINARY_DIR="${PROJECT_BINARY_DIR}"
    $<$<TARGET_EXISTS:sfmlearner_cli>:SFM_CLI="$<TARGET_FILE:sfmlearner_cli>">)
  sfm_target_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT ${T_TIMEOUT} COST ${T_COST} ENVIRONMENT "${SFM_TEST_ENV}")
endfunction()

# The core tests need LibTorch alone (they run on a GPU machine's CUDA build too).
sfm_test(geometry_test LIBS sfm_geometry SOURCES geometry/transforms_test.cc geometry/warp_test.cc)
sfm_test(models_test LIBS sfm_models sfm_geometry SOURCES models/models_test.cc)
sfm_test(losses_test LIBS sfm_losses SOURCES losses/align_test.cc losses/loss_test.cc losses/ssim_test.cc)

if(SFM_BUILD_APP)
  sfm_test(kitti_test LIBS sfmlearner SOURCES sfmlearner/io/kitti_test.cc)
  sfm_test(config_test LIBS sfmlearner spdlog::spdlog SOURCES sfmlearner/core/config_test.cc sfmlearner/core/error_test.cc)
  sfm_test(dataset_test LIBS sfmlearner SOURCES sfmlearner/data/dataset_test.cc)
  sfm_test(metrics_test LIBS sfmlearner SOURCES sfmlearner/metrics/metrics_test.cc)
  sfm_test(make3d_test LIBS sfmlearner ${SFM_MATIO_LIB} SOURCES sfmlearner/eval/make3d_test.cc)
  sfm_test(prepare_test LIBS sfmlearner SOURCES sfmlearner/data/prepare_test.cc)
  sfm_test(synth_test LIBS sfmlearner SOURCES sfmlearner/synth/synth_test.cc)
  sfm_test(tensorboard_test LIBS sfmlearner SOURCES sfmlearner/io/tensorboard_test.cc)
  sfm_test(trainer_test LIBS sfmlearner SOURCES sfmlearner/train/trainer_test.cc)
  sfm_test(cli_test LIBS sfmlearner SOURCES tools/cli_test.cc)
  sfm_test(demo_cli_test LIBS sfmlearner SOURCES tools/demo_cli_test.cc TIMEOUT 1800 COST 500)
  # The demo's own world and recipe for 1500 steps, on one thread.
  sfm_test(demo_learning_test LIBS sfmlearner SOURCES tools/demo_learning_test.cc TIMEOUT 2400 COST 1000)
  sfm_test(train_cli_test LIBS sfmlearner SOURCES tools/train_cli_test.cc)
  sfm_test(export_infer_test LIBS sfmlearner SOURCES tools/export_infer_test.cc)
  sfm_test(install_test LIBS sfmlearner SOURCES tools/install_test.cc)
  sfm_test(distributed_test LIBS sfmlearner SOURCES tools/distributed_test.cc)
  sfm_test(bad_input_test LIBS sfmlearner ${SFM_MATIO_LIB} SOURCES tools/bad_input_test.cc)
  sfm_test(interrupt_test LIBS sfmlearner SOURCES tools/interrupt_test.cc)
endif()

# Readers under fuzzing: the regression replay runs in every build; the
# libFuzzer targets only in a clang build with SFM_FUZZ=ON (scripts/sanitize.sh).
if(SFM_BUILD_APP)
  sfm_test(fuzz_regression_test LIBS sfmlearner SOURCES fuzz/fuzz_regression_test.cc fuzz/fuzz_targets.cc)
  if(SFM_FUZZ)
    add_library(sfm_fuzz_targets STATIC fuzz/fuzz_targets.cc)
    target_link_libraries(sfm_fuzz_targets PUBLIC sfmlearner)
    sfm_target_defaults(sfm_fuzz_targets)
    foreach(t cam_to_cam rigid_calib odometry_calib oxts poses times tum cam_txt split_list test_files config npy velodyne)
      add_executable(fuzz_${t} fuzz/fuzz_main.cc)
      target_compile_definitions(fuzz_${t} PRIVATE SFM_FUZZ_TARGET="${t}")
      target_link_libraries(fuzz_${t} PRIVATE sfm_fuzz_targets)
      target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    endforeach()
  endif()
endif()

# The GPU recipe's script, run as the suite can: on the CPU, tiny sizes, and a
# budget (0.06 s a run) that stops both runs before their 20 steps, so each
# curve ends at the step that spent it.
if(TARGET sfmlearner_cli)
  set(SFM_GPU_TINY "${CMAKE_CURRENT_BINARY_DIR}/gpu_train_tiny")
  add_test(NAME GpuTrainScript.RunsOnTheCpuWithinItsBudget
    COMMAND bash -c "set -e; rm -rf '${SFM_GPU_TINY}'
      bash scripts/gpu_train.sh --device cpu --tiny --minutes 0.001 --out '${SFM_GPU_TINY}' \
        --sfmlearner '$<TARGET_FILE:sfmlearner_cli>' > '${SFM_GPU_TINY}.log' 2>&1 || { cat '${SFM_GPU_TINY}.log'; exit 1; }
      for r in b4 b16; do
        last=$(tail -1 '${SFM_GPU_TINY}'/run_$r/heldout.csv | cut -d, -f1)
        echo \"$r: curve ends at step $last\"
        [ \"$last\" -gt 0 ] || exit 1
        [ \"$last\" -lt 20 ] || exit 1
      done
      grep -q 'train.max_seconds (0 s) spent at step' '${SFM_GPU_TINY}.log'
      grep -q 'gpu_train.sh: .* s in all on cpu' '${SFM_GPU_TINY}.log'"
    WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
  set_tests_properties(GpuTrainScript.RunsOnTheCpuWithinItsBudget PROPERTIES TIMEOUT 600 COST 200
    ENVIRONMENT "${SFM_TEST_ENV}")
endif()
