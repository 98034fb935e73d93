#include "models/script.h"

#include <torch/csrc/jit/ir/ir.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace sfm::models {

namespace nn = torch::nn;

namespace {

std::string num(double v) {
  char b[64];
  std::snprintf(b, sizeof(b), "%.17g", v);
  std::string s = b;
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // a float literal for TorchScript
  return s;
}

template <size_t D>
std::string ints(const torch::ExpandingArray<D>& a) {
  std::string s = "[";
  for (size_t i = 0; i < D; ++i) s += (i ? ", " : "") + std::to_string((*a)[i]);
  return s + "]";
}

template <typename Padding>
std::string pads(const Padding& p, const std::string& name) {
  const auto* a = c10::get_if<torch::ExpandingArray<2>>(&p);
  TORCH_CHECK(a != nullptr, "script: ", name, " uses a padding mode this exporter does not write");
  return ints(*a);
}

// Writes TorchScript statements over weights it registers on the module.
class Emitter {
 public:
  explicit Emitter(torch::jit::Module& module) : m_(module) {}

  // `out = layer(in)` for a Conv2d, ConvTranspose2d, BatchNorm2d, ReLU or ELU, or a
  // Sequential of them; `name` is the eager module's name (dots allowed).
  void layer(const std::string& name, const std::shared_ptr<nn::Module>& mod, const std::string& in,
             const std::string& out) {
    const std::string id = ident(name);
    if (auto* seq = mod->as<nn::Sequential>()) {
      std::string x = in;
      size_t i = 0;
      for (const auto& child : seq->children()) {
        layer(name + "." + std::to_string(i++), child, x, out);
        x = out;
      }
    } else if (auto* c = mod->as<nn::Conv2d>()) {
      const auto& o = c->options;
      std::string x = in, padding = pads(o.padding(), name);
      if (c10::get_if<torch::enumtype::kReplicate>(&o.padding_mode())) {
        // The edge repeated, then an unpadded convolution (what Conv2d does for this mode).
        const auto& p = *c10::get<torch::ExpandingArray<2>>(o.padding());
        line(out + " = torch.replication_pad2d(" + in + ", [" + std::to_string(p[1]) + ", " + std::to_string(p[1]) +
             ", " + std::to_string(p[0]) + ", " + std::to_string(p[0]) + "])");
        x = out, padding = "[0, 0]";
      } else {
        TORCH_CHECK(c10::get_if<torch::enumtype::kZeros>(&o.padding_mode()), "script: ", name,
                    " uses a padding mode this exporter does not write");
      }
      line(out + " = torch.conv2d(" + x + ", " + param(id + "_weight", c->weight) + ", " + param(id + "_bias", c->bias) +
           ", " + ints(o.stride()) + ", " + padding + ", " + ints(o.dilation()) + ", " + std::to_string(o.groups()) +
           ")");
    } else if (auto* d = mod->as<nn::ConvTranspose2d>()) {
      const auto& o = d->options;
      line(out + " = torch.conv_transpose2d(" + in + ", " + param(id + "_weight", d->weight) + ", " +
           param(id + "_bias", d->bias) + ", " + ints(o.stride()) + ", " + pads(o.padding(), name) + ", " +
           ints(o.output_padding()) + ", " + std::to_string(o.groups()) + ", " + ints(o.dilation()) + ")");
    } else if (auto* bn = mod->as<nn::BatchNorm2d>()) {
      const auto& o = bn->options;
      line(out + " = torch.batch_norm(" + in + ", " + param(id + "_weight", bn->weight) + ", " +
           param(id + "_bias", bn->bias) + ", " + param(id + "_running_mean", bn->running_mean, true) + ", " +
           param(id + "_running_var", bn->running_var, true) + ", False, " + num(o.momentum().value_or(0.1)) + ", " +
           num(o.eps()) + ", False)");
    } else if (mod->as<nn::ReLU>()) {
      line(out + " = torch.relu(" + in + ")");
    } else if (auto* e = mod->as<nn::ELU>()) {
      line(out + " = torch.elu(" + in + ", " + num(e->options.alpha()) + ", 1.0, 1.0)");
    } else {
      TORCH_CHECK(false, "script: no TorchScript form for module ", name, " (", mod->name(), ")");
    }
  }

  void line(const std::string& s) { code_ += "    " + s + "\n"; }
  void raw(const std::string& s) { code_ += s; }
  const std::string& code() const { return code_; }

 private:
  static std::string ident(std::string s) {
    for (char& c : s)
      if (c == '.') c = '_';
    return s;
  }
  std::string param(const std::string& id, const torch::Tensor& t, bool buffer = false) {
    if (!t.defined()) return "None";
    m_.register_parameter(id, t.detach().to(torch::kCPU).clone(), buffer);
    return "self." + id;
  }

  torch::jit::Module& m_;
  std::string code_;
};

// align(x, ref): models/blocks.cc align_to, written out.
std::string align_method(Align align) {
  std::string s =
      "def align(self, x, ref):\n"
      "    h = ref.size(2)\n"
      "    w = ref.size(3)\n"
      "    if x.size(2) == h and x.size(3) == w:\n"
      "        return x\n";
  if (align == Align::Crop) {
    s +=
        "    if x.size(2) >= h and x.size(3) >= w:\n"
        "        return x[:, :, :h, :w]\n";
  }
  s += "    return torch.upsample_nearest2d(x, [h, w], None, None)\n\n";
  return s;
}

std::shared_ptr<nn::Module> child(nn::Module& m, const std::string& name) { return m.named_children()[name]; }

}  // namespace

torch::jit::Module script_dispnet(DispNet& net) {
  torch::NoGradGuard no_grad;
  torch::jit::Module m("sfmlearner.DispNet");
  Emitter e(m);
  e.raw(align_method(net->options.align));
  e.raw("def forward(self, image):\n");
  e.line("s0 = image");
  e.line("x = image");
  for (int i = 1; i <= 7; ++i) {
    const std::string n = "cnv" + std::to_string(i);
    e.layer(n, child(*net, n), "x", "x");
    e.layer(n + "b", child(*net, n + "b"), "x", "x");
    if (i < 7) e.line("s" + std::to_string(i) + " = x");
  }
  bool have_disp = false;
  for (int level = 7; level >= 1; --level) {
    const std::string l = std::to_string(level), skip = "s" + std::to_string(level - 1);
    e.layer("upcnv" + l, child(*net, "upcnv" + l), "x", "up");
    e.line("up = self.align(up, " + skip + ")");
    std::string parts = "up";
    if (level >= 2) parts += ", " + skip;
    if (have_disp) {
      e.line("up_disp = torch.upsample_bilinear2d(disp, [2 * disp.size(2), 2 * disp.size(3)], False, 2.0, 2.0)");
      e.line("up_disp = self.align(up_disp, " + skip + ")");
      parts += ", up_disp";
    }
    e.line("x = torch.cat([" + parts + "], 1)");
    e.layer("icnv" + l, child(*net, "icnv" + l), "x", "x");
    if (level <= 4) {
      e.layer("disp" + l, child(*net, "disp" + l), "x", "d");
      if (net->options.disp_output == DispOutput::Log) {
        e.line("disp = " + num(kMinDisp) + " * torch.exp(" + num(kLogDispRange) + " * torch.sigmoid(d))");
      } else {
        e.line("disp = " + num(kDispScale) + " * torch.sigmoid(d) + " + num(kMinDisp));
      }
      have_disp = true;
    }
  }
  e.line("return disp");
  m.define(e.code());
  m.eval();
  return m;
}

namespace {

// In a frozen graph, every transposed convolution of upconv_relu's form (odd
// k, stride 2, padding (k - 1) / 2, output padding 1, a constant weight)
// becomes its sub-pixel form (models/blocks.h: constant_pad_nd, conv2d with
// the rearranged kernel as a constant, pixel_shuffle), so that
// optimize_for_inference gives it oneDNN's prepacked convolution instead of
// LibTorch's CPU slow path. Returns how many were rewritten.
int subpixel_upconvs(torch::jit::Graph& graph) {
  using torch::jit::Node;
  using torch::jit::Value;
  auto ints = [](Value* v) { return torch::jit::toIValue(v).value_or(c10::IValue()); };
  int rewritten = 0;
  for (auto it = graph.nodes().begin(); it != graph.nodes().end(); ++it) {
    Node* n = *it;
    if (n->kind() != c10::Symbol::fromQualString("aten::conv_transpose2d") || n->inputs().size() != 8) continue;
    const auto weight = torch::jit::toIValue(n->input(1)), bias = torch::jit::toIValue(n->input(2));
    if (!weight || !weight->isTensor() || !bias || !(bias->isTensor() || bias->isNone())) continue;
    const auto w = weight->toTensor();
    const auto stride = ints(n->input(3)), pad = ints(n->input(4)), out_pad = ints(n->input(5)),
               groups = ints(n->input(6)), dilation = ints(n->input(7));
    if (!stride.isIntList() || !pad.isIntList() || !out_pad.isIntList() || !groups.isInt() || !dilation.isIntList() ||
        w.dim() != 4)
      continue;
    const int64_t k = w.size(2);
    const auto eq = [](const c10::IValue& v, int64_t a) {
      const auto l = v.toIntVector();
      return l.size() == 2 && l[0] == a && l[1] == a;
    };
    if (k != w.size(3) || k % 2 != 1 || !eq(stride, 2) || !eq(pad, k / 2) || !eq(out_pad, 1) || !eq(dilation, 1) ||
        groups.toInt() != 1)
      continue;
    const auto f = subpixel_form(w, bias->isTensor() ? bias->toTensor() : torch::Tensor());
    torch::jit::WithInsertPoint guard(n);
    const int64_t a = f.pad_before, b = f.pad_after;
    Value* padded = graph.insert(c10::Symbol::fromQualString("aten::constant_pad_nd"),
                                 {n->input(0), std::vector<int64_t>{a, b, a, b}, 0.0});
    Value* y = graph.insert(c10::Symbol::fromQualString("aten::conv2d"),
                            {padded, graph.insertConstant(f.kernel),
                             f.bias.defined() ? graph.insertConstant(f.bias) : graph.insertConstant(c10::IValue()),
                             std::vector<int64_t>{1, 1}, std::vector<int64_t>{0, 0}, std::vector<int64_t>{1, 1},
                             int64_t{1}});
    Value* out = graph.insert(c10::Symbol::fromQualString("aten::pixel_shuffle"), {y, int64_t{2}});
    n->output()->replaceAllUsesWith(out);
    it.destroyCurrent();
    ++rewritten;
  }
  return rewritten;
}

}  // namespace

torch::jit::Module optimized_for_cpu(const torch::jit::Module& module) {
  torch::NoGradGuard no_grad;
  auto copy = module.clone();
  copy.eval();
  auto frozen = torch::jit::freeze(copy);
  subpixel_upconvs(*frozen.get_method("forward").graph());
  return torch::jit::optimize_for_inference(frozen);
}

torch::jit::Module optimized_dispnet(DispNet& net) { return optimized_for_cpu(script_dispnet(net)); }

torch::jit::Module script_posexpnet(PoseExpNet& net) {
  torch::NoGradGuard no_grad;
  const auto& o = net->options;
  const std::string n = std::to_string(o.num_sources);
  torch::jit::Module m("sfmlearner.PoseExpNet");
  Emitter e(m);
  e.raw(align_method(o.align));
  // encode: the input and conv1 .. conv7 features.
  e.raw("def encode(self, target, sources):\n");
  e.line(o.input == PoseInput::Differences
             ? "x = torch.cat([target, sources, sources - target.repeat([1, " + n + ", 1, 1])], 1)"
             : std::string("x = torch.cat([target, sources], 1)"));
  e.line("f0 = x");
  for (int i = 1; i <= 7; ++i) {
    e.layer("conv" + std::to_string(i), child(*net, "conv" + std::to_string(i)), "x", "x");
    e.line("f" + std::to_string(i) + " = x");
    if (i == 1 && o.input == PoseInput::CostVolume) {  // photometric_cost_volume, line for line
      const std::string rx = std::to_string(o.cost_radius), ry = std::to_string(kCostRadiusY);
      const std::string kh = std::to_string(2 * kCostRadiusY + 1), kw = std::to_string(2 * o.cost_radius + 1);
      e.line("t = torch.avg_pool2d(target, [2, 2], [2, 2], [0, 0], True)");
      e.line("s = torch.avg_pool2d(sources, [2, 2], [2, 2], [0, 0], True)");
      e.line("b = t.size(0)");
      e.line("h = t.size(2)");
      e.line("w = t.size(3)");
      e.line("padded = torch.replication_pad2d(s.reshape([b * " + n + ", 3, h, w]), [" + rx + ", " + rx + ", " + ry +
             ", " + ry + "])");
      e.line("shifted = torch.im2col(padded, [" + kh + ", " + kw + "], [1, 1], [0, 0], [1, 1]).view([b, " + n +
             ", 3, " + kh + " * " + kw + ", h, w])");
      e.line("costs = (shifted - t.view([b, 1, 3, 1, h, w])).abs().mean(2).reshape([b, " + n + " * " + kh + " * " +
             kw + ", h, w])");
      e.line("x = torch.cat([x, costs], 1)");
    }
  }
  if (o.input == PoseInput::CostVolume) {
    e.line("curve = costs.mean([2, 3]).view([costs.size(0), " + n + ", -1])");
    e.line("centred = curve - curve.mean(2, True)");
    e.line("g = (centred / (centred.pow(2).mean(2, True).sqrt() + 0.001)).view([costs.size(0), -1, 1, 1])");
  }
  e.line(o.input == PoseInput::CostVolume ? "return [f0, f1, f2, f3, f4, f5, f6, f7, g]"
                                          : "return [f0, f1, f2, f3, f4, f5, f6, f7]");
  e.raw("\ndef forward(self, target, sources):\n");
  e.line("f = self.encode(target, sources)");
  e.layer("pose_pred", child(*net, "pose_pred"), "f[7]", "p");
  e.line("p = p.mean([2, 3])");
  if (o.input == PoseInput::CostVolume) {
    e.layer("cost_pred", child(*net, "cost_pred"), "f[8]", "c");
    e.line("p = p + c.view([c.size(0), -1])");
  }
  e.line("p = " + num(kPoseScale) + " * p.reshape([-1, " + n + ", 6])");
  if (o.motion != PoseMotion::Free) {  // apply_pose_motion, line for line
    e.line("tz = p.select(2, 2)");
    e.line("rot = p.narrow(2, 3, 3)");
    if (o.motion == PoseMotion::VehicleConstantSpeed || o.motion == PoseMotion::VehicleConstantTurn) {
      std::string k;
      double kk = 0;
      for (int64_t i = 0; i < o.num_sources; ++i) {
        const auto off = static_cast<double>(source_offset(i, o.num_sources));
        k += (i ? ", " : "") + num(off);
        kk += off * off;
      }
      e.line("k = torch.tensor([" + k + "], dtype=p.dtype, device=p.device)");
      e.line("tz = (tz * k).sum(1, keepdim=True) / " + num(kk) + " * k");
      if (o.motion == PoseMotion::VehicleConstantTurn) {
        e.line("k3 = k.view([1, " + n + ", 1])");
        e.line("rot = (rot * k3).sum(1, keepdim=True) / " + num(kk) + " * k3");
      }
    }
    e.line("a = rot.select(2, 0) * 0.5");
    e.line("b = rot.select(2, 1) * 0.5");
    e.line("t = torch.stack([torch.sin(b), -torch.sin(a) * torch.cos(b), torch.cos(a) * torch.cos(b)], 2) * "
           "tz.unsqueeze(2)");
    e.line("p = torch.cat([t, rot], 2)");
  }
  e.line("return p");
  if (o.explainability) {
    e.raw("\ndef explainability(self, target, sources):\n");
    e.line("f = self.encode(target, sources)");
    e.line("m = f[5]");
    for (int j = 0; j < 5; ++j) {
      const std::string l = std::to_string(5 - j);
      e.layer("upcnv" + l, child(*net, "upcnv" + l), "m", "m");
      e.line("m = self.align(m, f[" + std::to_string(4 - j) + "])");
    }
    e.layer("mask1", child(*net, "mask1"), "m", "logits");
    e.line("b = logits.size(0)");
    e.line("return torch.softmax(logits.reshape([b, " + n +
           ", 2, logits.size(2), logits.size(3)]), 2).select(2, 1)");
  }
  m.define(e.code());
  m.eval();
  return m;
}

}  // namespace sfm::models
