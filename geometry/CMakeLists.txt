add_library(sfm_geometry
  transforms.cc
  warp.cc
)
target_include_directories(sfm_geometry PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(sfm_geometry PUBLIC torch)
sfm_target_defaults(sfm_geometry)
