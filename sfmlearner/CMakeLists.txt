# One library per stage of the pipeline; each links only what it uses, so the
# arrows below are the dependency graph (no stage reaches back up):
#
#   core     errors, all-or-nothing files, the config, the checkpoint format
#   io       images, KITTI files, .npy, pictures, TensorBoard events   <- core
#   metrics  depth metrics, ATE, trajectories                         <- io
#   data     prepare (raw data -> snippets), the snippet dataset       <- io
#   synth    the synthetic KITTI-format world                          <- io
#   deploy   TorchScript export, predictors, infer                     <- io, metrics
#   eval     eval-depth / eval-pose / eval-make3d drivers, report      <- deploy, metrics
#   train    the trainer, data-parallel, held-out curve, bench         <- data, eval
#   demo     the whole pipeline on the synthetic world                 <- everything
#
# sfmlearner (an interface library) is all of them, for tools/ and for users.

function(sfm_stage name)
  cmake_parse_arguments(S "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(${name} ${S_SOURCES})
  target_include_directories(${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:include>)
  target_link_libraries(${name} PUBLIC ${S_PUBLIC} PRIVATE ${S_PRIVATE})
  sfm_target_defaults(${name})
endfunction()

sfm_stage(sfm_core
  SOURCES core/checkpoint.cc core/config.cc core/error.cc core/fault.cc core/parallel.cc core/text_io.cc
  PUBLIC sfm_geometry sfm_models sfm_losses
  PRIVATE yaml-cpp spdlog::spdlog)
sfm_stage(sfm_io
  SOURCES io/image_io.cc io/kitti.cc io/npy.cc io/tensorboard.cc io/visualize.cc
  PUBLIC sfm_core ${OpenCV_LIBS} Eigen3::Eigen)
target_include_directories(sfm_io SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
sfm_stage(sfm_metrics
  SOURCES metrics/metrics.cc
  PUBLIC sfm_io)
sfm_stage(sfm_data
  SOURCES data/dataset.cc data/prepare.cc
  PUBLIC sfm_io
  PRIVATE spdlog::spdlog)
sfm_stage(sfm_synth
  SOURCES synth/synth.cc synth/kitti_writers.cc
  PUBLIC sfm_io
  PRIVATE spdlog::spdlog)
sfm_stage(sfm_deploy
  SOURCES deploy/export.cc deploy/infer.cc deploy/predictor.cc
  PUBLIC sfm_io
  PRIVATE sfm_metrics spdlog::spdlog)
sfm_stage(sfm_eval
  SOURCES eval/eval_tools.cc eval/make3d.cc eval/report.cc
  PUBLIC sfm_metrics sfm_losses
  PRIVATE sfm_deploy spdlog::spdlog ${SFM_MATIO_LIB})
sfm_stage(sfm_train
  SOURCES train/bench.cc train/distributed.cc train/heldout.cc train/local_ranks.cc train/trainer.cc
  PUBLIC sfm_data
  PRIVATE sfm_eval sfm_deploy sfm_metrics spdlog::spdlog)
sfm_stage(sfm_demo
  SOURCES demo/demo.cc
  PRIVATE sfm_train sfm_eval sfm_deploy sfm_synth sfm_data sfm_metrics spdlog::spdlog)

set(SFM_STAGES sfm_core sfm_io sfm_metrics sfm_data sfm_synth sfm_deploy sfm_eval sfm_train sfm_demo PARENT_SCOPE)
add_library(sfmlearner INTERFACE)
target_link_libraries(sfmlearner INTERFACE sfm_core sfm_io sfm_metrics sfm_data sfm_synth sfm_deploy sfm_eval
                      sfm_train sfm_demo)
