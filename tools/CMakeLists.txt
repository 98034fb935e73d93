add_executable(sfmlearner_cli
  main.cc
  cmd_bench.cc
  cmd_demo.cc
  cmd_eval.cc
  cmd_export.cc
  cmd_infer.cc
  cmd_launch.cc
  cmd_prepare.cc
  cmd_smoke.cc
  cmd_synth.cc
  cmd_train.cc
)
set_target_properties(sfmlearner_cli PROPERTIES OUTPUT_NAME sfmlearner)
target_link_libraries(sfmlearner_cli PRIVATE sfmlearner spdlog::spdlog ${CMAKE_DL_LIBS})
if(TARGET CLI11::CLI11)
  target_link_libraries(sfmlearner_cli PRIVATE CLI11::CLI11)
endif()
sfm_target_defaults(sfmlearner_cli)
