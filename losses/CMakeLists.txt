add_library(sfm_losses
  align.cc
  loss.cc
  ssim.cc
)
target_include_directories(sfm_losses PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(sfm_losses PUBLIC sfm_geometry torch)
sfm_target_defaults(sfm_losses)
