add_library(sfmlearner
  bench.cc
  checkpoint.cc
  config.cc
  dataset.cc
  demo.cc
  distributed.cc
  error.cc
  eval.cc
  eval_tools.cc
  export.cc
  fault.cc
  heldout.cc
  infer.cc
  kitti.cc
  make3d.cc
  image_io.cc
  npy.cc
  parallel.cc
  predictor.cc
  report.cc
  prepare.cc
  synth.cc
  tensorboard.cc
  text_io.cc
  trainer.cc
  visualize.cc
)
target_include_directories(sfmlearner PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(sfmlearner
  PUBLIC sfm_geometry sfm_models sfm_losses ${OpenCV_LIBS} Eigen3::Eigen
  PRIVATE yaml-cpp spdlog::spdlog ${SFM_MATIO_LIB})
target_include_directories(sfmlearner SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
sfm_target_defaults(sfmlearner)
