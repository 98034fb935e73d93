add_library(sfm_models
  blocks.cc
  dispnet.cc
  posexpnet.cc
  script.cc
)
target_include_directories(sfm_models PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(sfm_models PUBLIC torch)
sfm_target_defaults(sfm_models)
