// One name table per enumerated option: the config's reader and writer, its
// error messages and the exported model's description all spell the values
// from here.
#pragma once

#include "geometry/transforms.h"
#include "geometry/warp.h"
#include "losses/loss.h"
#include "models/blocks.h"
#include "sfmlearner/core/config.h"
#include "sfmlearner/core/name_table.h"

namespace sfm {

inline constexpr NameTable<models::Align, 2> kAlignNames{{{models::Align::Resize, "resize"}, {models::Align::Crop, "crop"}}};
inline constexpr NameTable<geometry::RotationMode, 2> kRotationNames{
    {{geometry::RotationMode::Euler, "euler"}, {geometry::RotationMode::Quaternion, "quaternion"}}};
inline constexpr NameTable<models::PoseInput, 3> kPoseInputNames{{{models::PoseInput::Frames, "frames"},
                                                                   {models::PoseInput::Differences, "differences"},
                                                                   {models::PoseInput::CostVolume, "cost_volume"}}};
inline constexpr NameTable<models::PoseMotion, 4> kPoseMotionNames{
    {{models::PoseMotion::Free, "free"},
     {models::PoseMotion::Vehicle, "vehicle"},
     {models::PoseMotion::VehicleConstantSpeed, "vehicle_constant_speed"},
     {models::PoseMotion::VehicleConstantTurn, "vehicle_constant_turn"}}};
inline constexpr NameTable<losses::Smoothness, 2> kSmoothnessNames{
    {{losses::Smoothness::SecondOrder, "second_order"}, {losses::Smoothness::EdgeAwareFirstOrder, "edge_aware"}}};
inline constexpr NameTable<geometry::Padding, 2> kPaddingNames{
    {{geometry::Padding::Zeros, "zeros"}, {geometry::Padding::Border, "border"}}};
inline constexpr NameTable<models::Activation, 2> kActivationNames{
    {{models::Activation::ReLU, "relu"}, {models::Activation::ELU, "elu"}}};
inline constexpr NameTable<models::ConvPadding, 2> kConvPaddingNames{
    {{models::ConvPadding::Zeros, "zeros"}, {models::ConvPadding::Replicate, "replicate"}}};
inline constexpr NameTable<models::DispOutput, 2> kDispOutputNames{
    {{models::DispOutput::Linear, "linear"}, {models::DispOutput::Log, "log"}}};
inline constexpr NameTable<BadSample, 2> kBadSampleNames{{{BadSample::Fail, "fail"}, {BadSample::Skip, "skip"}}};
inline constexpr NameTable<Optimizer, 2> kOptimizerNames{
    {{Optimizer::Adam, "adam"}, {Optimizer::AdamW, "adamw"}}};
inline constexpr NameTable<Schedule, 3> kScheduleNames{
    {{Schedule::Constant, "constant"}, {Schedule::Step, "step"}, {Schedule::Cosine, "cosine"}}};
inline constexpr NameTable<DistBackend, 3> kDistBackendNames{
    {{DistBackend::Auto, "auto"}, {DistBackend::Gloo, "gloo"}, {DistBackend::Nccl, "nccl"}}};
inline constexpr NameTable<InitNetworks, 2> kInitNetworksNames{
    {{InitNetworks::Both, "both"}, {InitNetworks::Depth, "depth"}}};
inline constexpr NameTable<Oracle, 4> kOracleNames{
    {{Oracle::None, "none"}, {Oracle::Pose, "pose"}, {Oracle::Depth, "depth"}, {Oracle::Both, "both"}}};

}  // namespace sfm
