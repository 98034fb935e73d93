// sfmlearner export: TorchScript models (and plain weights) from a checkpoint.
#include <cstdio>

#include "sfmlearner/core/error.h"
#include "sfmlearner/deploy/export.h"
#include "tools/commands.h"

namespace sfm::tools {

void add_export_command(CLI::App& app) {
  struct Args {
    std::string checkpoint, out, inspect;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand(
      "export", "Write depth.pt and pose.pt (TorchScript, for torch::jit::load / torch.jit.load) and their plain "
                "weights from a checkpoint, or describe an exported model");
  auto* ck = cmd->add_option("--checkpoint", a->checkpoint, "Training checkpoint (ckpt_<step>.pt or best.pt)");
  auto* out = cmd->add_option("--out", a->out, "Output folder for depth.pt, pose.pt, depth_state_dict.pt, pose_state_dict.pt");
  auto* inspect = cmd->add_option("--inspect", a->inspect, "Print what an exported model expects and returns");
  inspect->excludes(ck)->excludes(out);
  ck->needs(out);
  out->needs(ck);
  cmd->callback([a] {
    if (!a->inspect.empty()) {
      std::printf("%s", inspect_model(a->inspect).c_str());
      return;
    }
    if (a->checkpoint.empty()) throw Error("export: give --checkpoint C --out DIR, or --inspect FILE");
    const auto r = export_checkpoint(a->checkpoint, a->out);
    std::printf("exported step %lld:\n  %s\n  %s\n  %s\n  %s\n", static_cast<long long>(r.step), r.depth_model.c_str(),
                r.pose_model.c_str(), r.depth_weights.c_str(), r.pose_weights.c_str());
  });
}

}  // namespace sfm::tools
