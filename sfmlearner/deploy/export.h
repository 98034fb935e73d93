// TorchScript export of a training checkpoint, and loading of what it writes.
//
// `sfmlearner export` writes depth.pt and pose.pt: TorchScript modules
// (models/script.h) that load with torch::jit::load in C++ and torch.jit.load
// in Python with no code of ours, carrying their own description: a JSON
// extra file "sfmlearner.json" (input normalisation, size, frames, output
// convention, training step) and integer attributes height, width,
// seq_length. Next to them, depth_state_dict.pt and pose_state_dict.pt hold
// the plain weights as pickled {name: tensor} dicts (torch.load in Python).
#pragma once

#include <torch/script.h>

#include <string>

#include "geometry/transforms.h"

namespace sfm {

inline constexpr const char* kModelMetaFile = "sfmlearner.json";
inline constexpr const char* kModelFormat = "sfmlearner-torchscript-1";

struct ExportResult {
  std::string depth_model, pose_model, depth_weights, pose_weights;
  int64_t step = 0;
};

// Writes the four files into out_dir (each written to a temporary name, then renamed).
ExportResult export_checkpoint(const std::string& checkpoint, const std::string& out_dir);

// An exported model and its description.
struct ScriptedModel {
  torch::jit::Module module;
  std::string meta_json;  // the sfmlearner.json extra file
  std::string kind;       // "depth" | "pose"
  int64_t height = 0, width = 0, seq_length = 0;
  bool explainability = false;
  // How a pose model's rotation is decoded (its "rotation" entry; files
  // written before it existed are Euler).
  geometry::RotationMode rotation = geometry::RotationMode::Euler;
};

// True when `path` is a model written by export (it carries sfmlearner.json);
// false for anything else torch::jit::load reads (e.g. a training checkpoint).
bool is_exported_model(const std::string& path);
ScriptedModel load_exported_model(const std::string& path, const torch::Device& device = torch::kCPU);

// Human-readable description of an exported model (export --inspect).
std::string inspect_model(const std::string& path);

}  // namespace sfm
