#include <gtest/gtest.h>

#include "geometry/transforms.h"
#include "models/dispnet.h"
#include "models/posexpnet.h"
#include "models/script.h"
#include "tests/gradcheck.h"

#include <cmath>
#include <sstream>

namespace sfm::models {
namespace {

void expect_shape(const torch::Tensor& t, std::vector<int64_t> shape) {
  EXPECT_EQ(t.sizes().vec(), shape);
}

TEST(DispNet, ParameterCountAtWidthOneIsThePapers) {
  DispNet net;
  EXPECT_EQ(count_parameters(*net), 31596900);
  // Batch norm removes the conv biases and adds (gamma, beta) per channel.
  DispNet bn(DispNetOptions{1.0, true});
  EXPECT_NE(count_parameters(*bn), count_parameters(*net));
  EXPECT_LT(count_parameters(*DispNet(DispNetOptions{0.25})), 31596900 / 10);
}

TEST(PoseExpNet, ParameterCountFollowsTheLayout) {
  // conv1..7: 7072 + 12832 + 18496 + 73856 + 295168 + 590080 + 590080
  // pose 1x1: 256 * 12 + 12 = 3084
  // upcnv5..1: 590080 + 295040 + 73792 + 51232 + 25104
  // mask4..1 (3x3, 2N = 4 channels): 4612 + 2308 + 1156 + 580
  EXPECT_EQ(count_parameters(*PoseExpNet()), 2634572);
  PoseExpNetOptions no_mask;
  no_mask.explainability = false;
  EXPECT_EQ(count_parameters(*PoseExpNet(no_mask)), 7072 + 12832 + 18496 + 73856 + 295168 + 590080 + 590080 + 3084);
  PoseExpNetOptions five;
  five.num_sources = 4;
  // The first conv sees 15 channels instead of 9; the heads predict 24 and 8 channels.
  const int64_t delta = 6 * 16 * 49 + (256 * 12 + 12) + (128 + 64 + 32 + 16) * 4 * 9 + 4 * 4;
  EXPECT_EQ(count_parameters(*PoseExpNet(five)), 2634572 + delta);
}

TEST(DispNet, ShapesAndRangeAt128x416And256x512) {
  torch::NoGradGuard no_grad;
  DispNet net;
  for (auto [h, w] : {std::pair<int64_t, int64_t>{128, 416}, {256, 512}}) {
    const auto out = net->forward(torch::rand({1, 3, h, w}) * 2 - 1);
    ASSERT_EQ(out.disparities.size(), 4u);
    for (int64_t s = 0; s < 4; ++s) {
      expect_shape(out.disparities[s], {1, 1, h >> s, w >> s});
      EXPECT_GT(out.disparities[s].min().item<float>(), 0.01f);
      EXPECT_LT(out.disparities[s].max().item<float>(), 10.01f);
    }
  }
}

TEST(DispNet, OddSizesAlignByResizeOrCrop) {
  torch::NoGradGuard no_grad;
  for (auto align : {Align::Resize, Align::Crop}) {
    DispNet net(DispNetOptions{0.25, false, align});
    const auto out = net->forward(torch::rand({2, 3, 64, 208}));
    expect_shape(out.disparities[0], {2, 1, 64, 208});
    expect_shape(out.disparities[3], {2, 1, 8, 26});
  }
}

// The log form spans the linear form's range, its ends and its middle where
// they should be: equal steps in x are equal factors in disparity.
TEST(DispNet, LogOutputSpansTheSameRangeEvenlyInLogDisparity) {
  const auto x = torch::tensor({-30.0, -1.0, 0.0, 1.0, 30.0}, torch::kDouble);
  const auto lin = disparity_from_logit(x, DispOutput::Linear);
  const auto log = disparity_from_logit(x, DispOutput::Log);
  EXPECT_NEAR(log[0].item<double>(), kMinDisp, 1e-9);
  EXPECT_NEAR(log[4].item<double>(), kMinDisp + kDispScale, 1e-9);
  EXPECT_NEAR(lin[4].item<double>(), kMinDisp + kDispScale, 1e-9);
  EXPECT_NEAR(log[2].item<double>(), std::sqrt(kMinDisp * (kMinDisp + kDispScale)), 1e-9);  // the geometric middle
  const auto s = torch::sigmoid(x);
  const auto expected_log_ratio = std::log(1001.0) * (s.narrow(0, 1, 4) - s.narrow(0, 0, 4));
  EXPECT_LT((log.narrow(0, 1, 4).log() - log.narrow(0, 0, 4).log() - expected_log_ratio).abs().max().item<double>(), 1e-9);
  for (double d : {0.02, 0.3, 2.5, 9.9}) {
    for (auto form : {DispOutput::Linear, DispOutput::Log}) {
      const auto back = disparity_from_logit(torch::tensor(logit_for_disparity(d, form), torch::kDouble), form);
      EXPECT_NEAR(back.item<double>(), d, 1e-9 * d);
    }
  }
  EXPECT_THROW(logit_for_disparity(10.5, DispOutput::Log), c10::Error);
}

TEST(DispNet, SaturatedInputStillGivesDisparityInRange) {
  torch::NoGradGuard no_grad;
  DispNet net(DispNetOptions{0.25});
  const auto out = net->forward(torch::full({1, 3, 64, 64}, 1000.0));
  EXPECT_GE(out.disparities[0].min().item<float>(), 0.01f);
  EXPECT_LE(out.disparities[0].max().item<float>(), 10.01f);
}

TEST(DispNet, InitialDisparitySetsWhatTheUntrainedNetworkPredicts) {
  torch::manual_seed(0);
  const auto image = torch::rand({2, 3, 64, 208}) * 2 - 1;
  // The median disparity of each scale of an untrained network; the random
  // weights move it by up to about a factor 2 either way.
  for (const double initial : {1.0, 0.3}) {
    DispNetOptions o;
    o.width = 0.25;
    o.initial_disparity = initial;
    DispNet net(o);
    torch::NoGradGuard no_grad;
    for (const auto& d : net->forward(image).disparities) {
      const double m = d.median().item<double>();
      EXPECT_GT(m, initial / 2) << initial;
      EXPECT_LT(m, initial * 2) << initial;
    }
    for (const auto& head : net->disp_heads)  // sigmoid(bias) * 10 + 0.01 = initial
      EXPECT_NEAR(10 * torch::sigmoid(head->bias).item<double>() + 0.01, initial, 1e-6);
  }
  // The log form: 0.01 * 1001^sigmoid(bias) = initial, and the untrained
  // medians near it. Its output moves by 1.5 times the linear form's factor
  // for the same change in x at this disparity (log 1001 sigmoid' = 1.1 against
  // 10 sigmoid' / 2.5 = 0.75), so the random weights' reach is wider, within 3.
  {
    DispNetOptions o;
    o.width = 0.25;
    o.initial_disparity = 2.5;
    o.disp_output = DispOutput::Log;
    DispNet net(o);
    for (const auto& head : net->disp_heads)
      EXPECT_NEAR(0.01 * std::pow(1001.0, torch::sigmoid(head->bias).item<double>()), 2.5, 1e-5);
    torch::NoGradGuard no_grad;
    for (const auto& d : net->forward(image).disparities) {
      EXPECT_GT(d.median().item<double>(), 2.5 / 3);
      EXPECT_LT(d.median().item<double>(), 2.5 * 3);
    }
  }
  DispNetOptions bad;
  bad.initial_disparity = 10.5;
  EXPECT_THROW(DispNet{bad}, c10::Error);
}

TEST(PoseExpNet, InitialSpeedStartsAtAConstantForwardMotion) {
  EXPECT_EQ(source_offset(0, 2), -1);
  EXPECT_EQ(source_offset(1, 2), 1);
  const std::vector<int64_t> five{source_offset(0, 4), source_offset(1, 4), source_offset(2, 4), source_offset(3, 4)};
  EXPECT_EQ(five, (std::vector<int64_t>{-2, -1, 1, 2}));
  torch::manual_seed(0);
  const auto target = torch::rand({2, 3, 64, 208}) * 2 - 1;
  const auto sources = torch::rand({2, 12, 64, 208}) * 2 - 1;
  const double speed = 0.05;
  PoseExpNetOptions o;
  o.num_sources = 4;
  o.width = 0.25;
  o.explainability = false;
  torch::manual_seed(1);
  PoseExpNet at_rest(o);
  o.initial_speed = speed;
  torch::manual_seed(1);
  PoseExpNet moving(o);
  torch::NoGradGuard no_grad;
  const auto rest = at_rest->forward(target, sources).pose;
  const auto pose = moving->forward(target, sources).pose;
  // The same random weights: only t_z moves, by -k * speed for the source k frames away
  // (src_from_tgt: a source ahead of the target sees the scene nearer).
  const auto shift = (pose - rest).mean(0);  // [N,6]
  for (int64_t i = 0; i < 4; ++i) {
    for (int64_t j = 0; j < 6; ++j) {
      const double expected = j == 2 ? -static_cast<double>(five[i]) * speed : 0.0;
      EXPECT_NEAR(shift[i][j].item<double>(), expected, 1e-6) << "source " << i << " component " << j;
    }
  }
  // The random weights' own motion is small beside the prior's.
  EXPECT_LT(rest.abs().max().item<double>(), 0.2 * speed);
  o.initial_speed = -0.1;
  EXPECT_THROW(PoseExpNet{o}, c10::Error);
}

TEST(PoseExpNet, VehicleMotionPutsTheCameraOnTheArc) {
  torch::manual_seed(4);
  const auto raw = (torch::rand({3, 4, 6}) - 0.5) * 0.2;  // [B,N,6], rotations up to 0.1 rad
  EXPECT_TRUE(torch::equal(apply_pose_motion(raw, PoseMotion::Free), raw));
  const auto veh = apply_pose_motion(raw, PoseMotion::Vehicle);
  // The rotation as predicted; the translation tz along the axis turned by
  // half of it (computed here with the geometry's own rotation matrices).
  EXPECT_TRUE(torch::equal(veh.narrow(2, 3, 3), raw.narrow(2, 3, 3)));
  const auto axis = geometry::euler_to_matrix(raw.narrow(2, 3, 3).reshape({-1, 3}) * 0.5).select(2, 2).view({3, 4, 3});
  EXPECT_LT((veh.narrow(2, 0, 3) - axis * raw.select(2, 2).unsqueeze(2)).abs().max().item<double>(), 1e-6);
  // For a pure turn the source's camera centre (in the target's frame) lies at
  // half the source's heading: a car's chord.
  auto turn = torch::zeros({1, 1, 6});
  turn[0][0][4] = -0.1;  // src_from_tgt turned -0.1 about y: the source heads 0.1 to the right
  turn[0][0][2] = -1.0;  // one unit forward
  const auto T = geometry::pose_vec_to_mat(apply_pose_motion(turn, PoseMotion::Vehicle).view({1, 6}));
  const auto R = T.narrow(2, 0, 3), t = T.narrow(2, 3, 1);
  const auto centre = -torch::matmul(R.transpose(1, 2), t).view({3});
  EXPECT_NEAR(centre[0].item<double>(), std::sin(0.05), 1e-6);
  EXPECT_NEAR(centre[1].item<double>(), 0.0, 1e-6);
  EXPECT_NEAR(centre[2].item<double>(), std::cos(0.05), 1e-6);
  // Constant speed: tz_i = k_i v with v the least-squares fit of the raw tz.
  const auto cs = apply_pose_motion(raw, PoseMotion::VehicleConstantSpeed);
  const auto k = torch::tensor({-2.0, -1.0, 1.0, 2.0});
  const auto v = (raw.select(2, 2) * k).sum(1) / 10.0;  // [B]
  const auto tz_cs = cs.narrow(2, 0, 3).norm(2, 2) * torch::sign(cs.select(2, 2));
  EXPECT_LT((tz_cs - v.unsqueeze(1) * k).abs().max().item<double>(), 1e-6);
  EXPECT_TRUE(torch::equal(cs.narrow(2, 3, 3), raw.narrow(2, 3, 3)));
  // Constant turn: the same speed, and each rotation r_i = k_i w with w the
  // least-squares fit of the raw rotations; the translation turned by it.
  const auto ct = apply_pose_motion(raw, PoseMotion::VehicleConstantTurn);
  const auto w = (raw.narrow(2, 3, 3) * k.view({1, 4, 1})).sum(1, true) / 10.0;  // [B,1,3]
  EXPECT_LT((ct.narrow(2, 3, 3) - w * k.view({1, 4, 1})).abs().max().item<double>(), 1e-6);
  const auto tz_ct = ct.narrow(2, 0, 3).norm(2, 2) * torch::sign(ct.select(2, 2));
  EXPECT_LT((tz_ct - v.unsqueeze(1) * k).abs().max().item<double>(), 1e-6);
  const auto axis_ct = geometry::euler_to_matrix(ct.narrow(2, 3, 3).reshape({-1, 3}) * 0.5).select(2, 2).view({3, 4, 3});
  EXPECT_LT((ct.narrow(2, 0, 3) - axis_ct * tz_ct.unsqueeze(2)).abs().max().item<double>(), 1e-6);
  // A snippet already on one arc is left as it is.
  auto arc = torch::zeros({1, 4, 6});
  for (int i = 0; i < 4; ++i) {
    arc[0][i][2] = -0.5 * k[i].item<double>();
    arc[0][i][4] = 0.03 * k[i].item<double>();
  }
  EXPECT_LT((apply_pose_motion(arc, PoseMotion::VehicleConstantTurn) - apply_pose_motion(arc, PoseMotion::Vehicle))
                .abs()
                .max()
                .item<double>(),
            1e-6);
}

TEST(PoseExpNet, ShapesAndMasksAt128x416) {
  torch::NoGradGuard no_grad;
  PoseExpNetOptions o;
  o.num_sources = 2;
  PoseExpNet net(o);
  const auto out = net->forward(torch::rand({3, 3, 128, 416}), torch::rand({3, 6, 128, 416}));
  expect_shape(out.pose, {3, 2, 6});
  ASSERT_EQ(out.exp_logits.size(), 4u);
  for (int64_t s = 0; s < 4; ++s) {
    expect_shape(out.exp_logits[s], {3, 4, 128 >> s, 416 >> s});
    const auto m = explainability_mask(out.exp_logits[s]);
    expect_shape(m, {3, 2, 128 >> s, 416 >> s});
    // Softmax over a pair: the "unexplainable" channel is exactly 1 - E_s.
    const auto pair = torch::softmax(out.exp_logits[s].reshape({3, 2, 2, 128 >> s, 416 >> s}), 2);
    EXPECT_LT((pair.sum(2) - 1).abs().max().item<float>(), 1e-6);
    EXPECT_TRUE(torch::allclose(pair.select(2, 1), m));
  }
  // Poses are the 1x1 conv's spatial mean times 0.01: small at initialisation.
  EXPECT_LT(out.pose.abs().max().item<float>(), 0.1f);
}

TEST(PoseExpNet, FiveFrameAndOddSizeAndNoMask) {
  torch::NoGradGuard no_grad;
  PoseExpNetOptions o;
  o.num_sources = 4;
  o.width = 0.25;
  PoseExpNet net(o);
  const auto out = net->forward(torch::rand({1, 3, 64, 208}), torch::rand({1, 12, 64, 208}));
  expect_shape(out.pose, {1, 4, 6});
  expect_shape(out.exp_logits[0], {1, 8, 64, 208});  // aligned, though 208 is not a multiple of 32
  expect_shape(out.exp_logits[3], {1, 8, 8, 26});
  o.explainability = false;
  EXPECT_TRUE(PoseExpNet(o)->forward(torch::rand({1, 3, 64, 64}), torch::rand({1, 12, 64, 64})).exp_logits.empty());
  EXPECT_THROW(net->forward(torch::rand({1, 3, 64, 64}), torch::rand({1, 6, 64, 64})), c10::Error);
}

TEST(Models, TrainAndEvalReturnTheSameStructure) {
  DispNet disp(DispNetOptions{0.25});
  PoseExpNetOptions o;
  o.width = 0.25;
  PoseExpNet pose(o);
  const auto x = torch::rand({1, 3, 64, 64});
  const auto y = torch::rand({1, 6, 64, 64});
  const auto d_train = disp->forward(x);
  const auto p_train = pose->forward(x, y);
  disp->eval();
  pose->eval();
  torch::NoGradGuard no_grad;
  const auto d_eval = disp->forward(x);
  const auto p_eval = pose->forward(x, y);
  ASSERT_EQ(d_train.disparities.size(), d_eval.disparities.size());
  ASSERT_EQ(p_train.exp_logits.size(), p_eval.exp_logits.size());
  // Without batch norm or dropout, train and eval compute the same function.
  EXPECT_TRUE(torch::allclose(d_train.disparities[0], d_eval.disparities[0]));
  EXPECT_TRUE(torch::allclose(p_train.pose, p_eval.pose));
}

TEST(Models, XavierInitialisationAndZeroBiases) {
  DispNet net;
  const auto params = net->named_parameters();
  const auto& w = params["cnv1.0.weight"];  // [32,3,7,7]
  const double fan_in = 3 * 49, fan_out = 32 * 49;
  const double bound = std::sqrt(6.0 / (fan_in + fan_out));
  EXPECT_LE(w.abs().max().item<double>(), bound + 1e-7);
  EXPECT_GT(w.abs().max().item<double>(), 0.9 * bound);
  EXPECT_EQ(params["cnv1.0.bias"].abs().max().item<float>(), 0.0f);
  EXPECT_EQ(params["disp1.bias"].abs().max().item<float>(), 0.0f);
}

// Perturbs every parameter and buffer so the comparison is not of a freshly
// initialised network (zero biases, unit batch-norm statistics).
template <typename Net>
void randomise(Net& net) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(7);
  for (auto& p : net->parameters()) p.add_(0.05 * torch::randn_like(p));
  for (auto& b : net->buffers())
    if (b.is_floating_point()) b.copy_(0.5 + torch::rand_like(b));
}

// Random weights for `a`, and the same ones for `b` (two DispNets of one shape).
void randomise_into(DispNet& a, DispNet& b) {
  torch::NoGradGuard no_grad;
  randomise(a);
  auto from = a->named_parameters();
  for (auto& p : b->named_parameters()) p.value().copy_(from[p.key()]);
}

torch::jit::Module round_trip(torch::jit::Module m) {
  std::stringstream ss;
  m.save(ss);
  return torch::jit::load(ss);
}

// model.decoder_activation: elu puts ELU after DispNet's 14 decoder layers
// (upconvs, iconvs) and keeps ReLU in its 14 encoder layers; the parameters
// are the same, so only the nonlinearity differs, and where a decoder unit's
// input is negative its gradient is not zero.
TEST(DispNet, EluDecoderChangesOnlyTheDecodersNonlinearity) {
  DispNet relu(DispNetOptions{0.25});
  DispNet elu(DispNetOptions{0.25, false, Align::Resize, 0, Activation::ELU});
  auto count = [](DispNet& n, auto tag) {
    int c = 0;
    for (auto& m : n->modules(false)) c += m->as<decltype(tag)>() != nullptr;
    return c;
  };
  EXPECT_EQ(count(relu, torch::nn::ReLUImpl(torch::nn::ReLUOptions())), 28);
  EXPECT_EQ(count(relu, torch::nn::ELUImpl(torch::nn::ELUOptions())), 0);
  EXPECT_EQ(count(elu, torch::nn::ReLUImpl(torch::nn::ReLUOptions())), 14);
  EXPECT_EQ(count(elu, torch::nn::ELUImpl(torch::nn::ELUOptions())), 14);
  for (const auto& name : {"cnv1", "cnv7b"}) {
    EXPECT_NE(elu->named_children()[name]->as<torch::nn::Sequential>()->ptr(1)->as<torch::nn::ReLU>(), nullptr) << name;
  }
  for (const auto& name : {"upcnv7", "icnv1"}) {
    EXPECT_NE(elu->named_children()[name]->as<torch::nn::Sequential>()->ptr(1)->as<torch::nn::ELU>(), nullptr) << name;
  }
  ASSERT_EQ(relu->parameters().size(), elu->parameters().size());
  randomise_into(relu, elu);
  torch::manual_seed(3);
  const auto x = torch::rand({2, 3, 64, 64}) * 2 - 1;
  const auto dr = relu->forward(x).disparities[0];
  const auto de = elu->forward(x).disparities[0];
  EXPECT_GT((dr - de).abs().max().item<double>(), 1e-4);  // a different function of the same weights
  de.sum().backward();
  for (const auto& p : elu->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().max().item<double>(), 0.0) << p.key();
  }
}

// model.decoder_padding: replicate pads DispNet's 7 iconvs and 4 prediction
// layers with their edge pixels; the encoder and the transposed upconvs keep
// zeros. The same weights then give the same disparity inside and another at
// the border, where a zero frame no longer enters.
TEST(DispNet, ReplicatePaddingChangesOnlyTheDecodersBorder) {
  torch::manual_seed(3);  // the weights too: an unseeded draw left every gradient 0 once in CI
  DispNet zeros(DispNetOptions{0.25});
  DispNet rep(DispNetOptions{0.25, false, Align::Resize, 0, Activation::ReLU, DispOutput::Linear,
                             ConvPadding::Replicate});
  int replicated = 0, zero_padded = 0;
  for (auto& m : rep->modules(false)) {
    if (auto* c = m->as<torch::nn::Conv2d>()) {
      const bool r = c10::get_if<torch::enumtype::kReplicate>(&c->options.padding_mode()) != nullptr;
      replicated += r, zero_padded += !r;
    }
  }
  EXPECT_EQ(replicated, 11);   // icnv7..icnv1, disp4..disp1
  EXPECT_EQ(zero_padded, 14);  // cnv1..cnv7b
  for (auto& m : zeros->modules(false)) {
    if (auto* c = m->as<torch::nn::Conv2d>()) {
      EXPECT_NE(c10::get_if<torch::enumtype::kZeros>(&c->options.padding_mode()), nullptr);
    }
  }
  randomise_into(zeros, rep);
  torch::manual_seed(4);
  const auto x = torch::rand({1, 3, 64, 64}) * 2 - 1;
  const auto dz = zeros->forward(x).disparities[0];
  const auto dr = rep->forward(x).disparities[0];
  EXPECT_GT((dz - dr).abs().max().item<double>(), 1e-4);  // another function of the same weights
  // Every decoder layer's border reaches the whole map at the coarse levels,
  // so the difference is largest at the edge: its border row differs more
  // than the middle rows.
  const auto diff = (dz - dr).abs();
  EXPECT_GT(diff.select(2, 0).mean().item<double>(), diff.slice(2, 28, 36).mean().item<double>());
  dr.sum().backward();
  for (const auto& p : rep->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().max().item<double>(), 0.0) << p.key();
  }
}

TEST(Script, DispNetMatchesEagerAtAnySizeAndAfterSaving) {
  for (bool bn : {false, true}) {
    for (Align align : {Align::Resize, Align::Crop}) {
      for (Activation act : {Activation::ReLU, Activation::ELU}) {
        // The log output where the network has ELUs too, the replicated border where it crops:
        // each pairing is exported alike.
        const auto form = act == Activation::ELU ? DispOutput::Log : DispOutput::Linear;
        const auto pad = align == Align::Crop ? ConvPadding::Replicate : ConvPadding::Zeros;
        DispNet net(DispNetOptions{0.25, bn, align, 0, act, form, pad});
        randomise(net);
        net->eval();
        auto scripted = round_trip(script_dispnet(net));
        for (auto hw : {std::pair<int64_t, int64_t>{128, 416}, {70, 90}}) {
          torch::NoGradGuard no_grad;
          const auto x = torch::rand({2, 3, hw.first, hw.second}) * 2 - 1;
          const auto eager = net->forward(x).disparities[0];
          const auto jit = scripted.forward({x}).toTensor();
          ASSERT_EQ(jit.sizes(), eager.sizes());
          EXPECT_LT((jit - eager).abs().max().item<double>(), 1e-5) << "bn " << bn << " size " << hw.first;
          EXPECT_GT(eager.std().item<double>(), 1e-3);  // not a constant map
        }
      }
    }
  }
}

// What DepthPredictor runs on the CPU: frozen, the transposed convolutions in
// their sub-pixel form, oneDNN's prepacked convolutions. The same disparities
// as the eager network at the sizes inference uses and at odd ones.
TEST(Script, OptimizedDispNetMatchesEagerAtAnySize) {
  for (bool bn : {false, true}) {
    for (Align align : {Align::Resize, Align::Crop}) {
      for (Activation act : {Activation::ReLU, Activation::ELU}) {
        SCOPED_TRACE(act == Activation::ELU ? "elu, log output" : "relu");
        SCOPED_TRACE(align == Align::Crop ? "crop, replicate padding" : "resize");
        const auto form = act == Activation::ELU ? DispOutput::Log : DispOutput::Linear;
        const auto pad = align == Align::Crop ? ConvPadding::Replicate : ConvPadding::Zeros;
        DispNet net(DispNetOptions{0.25, bn, align, 0, act, form, pad});
        randomise(net);
        net->eval();
        auto fast = optimized_dispnet(net);
        auto plain = script_dispnet(net);
        // An exported model, loaded: the path of DepthPredictor("depth.pt").
        auto loaded = optimized_for_cpu(round_trip(plain));
        auto transposed = [](torch::jit::Module& m) {
          int n = 0;
          for (const auto* node : m.get_method("forward").graph()->nodes())
            n += node->kind() == c10::Symbol::fromQualString("aten::conv_transpose2d");
          return n;
        };
        EXPECT_EQ(transposed(plain), 7);  // DispNet's upconvs, as exported
        EXPECT_EQ(transposed(fast), 0);   // all in sub-pixel form
        EXPECT_EQ(transposed(loaded), 0);
        for (auto hw : {std::pair<int64_t, int64_t>{128, 416}, {70, 90}}) {
          torch::NoGradGuard no_grad;
          const auto x = torch::rand({1, 3, hw.first, hw.second}) * 2 - 1;
          const auto eager = net->forward(x).disparities[0];
          for (auto* m : {&fast, &loaded}) {
            const auto jit = m->forward({x}).toTensor();
            ASSERT_EQ(jit.sizes(), eager.sizes());
            EXPECT_FALSE(jit.is_mkldnn());
            EXPECT_LT((jit - eager).abs().max().item<double>(), 1e-4) << "bn " << bn << " size " << hw.first;
          }
          EXPECT_GT(eager.std().item<double>(), 1e-3);
        }
        // Frozen: later changes to the network do not reach it.
        {
          torch::NoGradGuard no_grad;
          for (auto& p : net->parameters()) p.mul_(0.5);
          const auto x = torch::rand({1, 3, 64, 64}) * 2 - 1;
          EXPECT_LT((fast.forward({x}).toTensor() - plain.forward({x}).toTensor()).abs().max().item<double>(), 1e-4);
          EXPECT_GT((fast.forward({x}).toTensor() - net->forward(x).disparities[0]).abs().max().item<double>(), 1e-3);
        }
      }
    }
  }
}

TEST(Script, PoseExpNetMatchesEagerPoseAndMask) {
  for (int variant = 0; variant < 5; ++variant) {
    const bool bn = variant == 1;
    PoseExpNetOptions o;
    o.num_sources = 4;
    o.width = 0.25;
    o.batch_norm = bn;
    o.motion = variant == 2   ? PoseMotion::Vehicle
               : variant == 3 ? PoseMotion::VehicleConstantSpeed
               : variant == 4 ? PoseMotion::VehicleConstantTurn
                              : PoseMotion::Free;
    PoseExpNet net(o);
    randomise(net);
    net->eval();
    auto scripted = round_trip(script_posexpnet(net));
    torch::NoGradGuard no_grad;
    const auto tgt = torch::rand({2, 3, 128, 416}) * 2 - 1, src = torch::rand({2, 12, 128, 416}) * 2 - 1;
    const auto eager = net->forward(tgt, src);
    const auto pose = scripted.forward({tgt, src}).toTensor();
    ASSERT_EQ(pose.sizes(), eager.pose.sizes());
    EXPECT_LT((pose - eager.pose).abs().max().item<double>(), 1e-5);
    const auto mask = scripted.get_method("explainability")({tgt, src}).toTensor();
    const auto want = explainability_mask(eager.exp_logits[0]);
    ASSERT_EQ(mask.sizes(), want.sizes());
    EXPECT_LT((mask - want).abs().max().item<double>(), 1e-5);
  }
  PoseExpNetOptions plain;
  plain.explainability = false;
  plain.width = 0.25;
  PoseExpNet net(plain);
  auto scripted = script_posexpnet(net);
  EXPECT_FALSE(scripted.find_method("explainability").has_value());
}

// With pose_input Differences, conv1 also sees source i - target: the same
// network as a frames-only one whose conv1 folds those weights in (target:
// W_t - sum_i D_i, source i: W_i + D_i), and it has 3N more input channels.
TEST(PoseExpNet, DifferenceInputIsSourceMinusTarget) {
  torch::NoGradGuard no_grad;
  PoseExpNetOptions o;
  o.num_sources = 4;
  o.width = 0.25;
  o.explainability = false;
  o.input = PoseInput::Differences;
  PoseExpNet diff(o);
  o.input = PoseInput::Frames;
  PoseExpNet frames(o);
  auto* c1 = diff->encoder[0]->ptr(0)->as<torch::nn::Conv2d>();
  auto* f1 = frames->encoder[0]->ptr(0)->as<torch::nn::Conv2d>();
  ASSERT_EQ(c1->weight.size(1), 27);
  ASSERT_EQ(f1->weight.size(1), 15);
  c1->weight.normal_(0, 0.1);
  const auto w = c1->weight;
  auto folded = w.slice(1, 0, 15).clone();
  for (int64_t i = 0; i < 4; ++i) {
    const auto d = w.slice(1, 15 + 3 * i, 18 + 3 * i);
    folded.slice(1, 0, 3) -= d;
    folded.slice(1, 3 + 3 * i, 6 + 3 * i) += d;
  }
  f1->weight.copy_(folded);
  auto fp = frames->named_parameters(), dp = diff->named_parameters();
  for (const auto& kv : dp) {
    if (kv.key() != "conv1.0.weight") fp[kv.key()].copy_(kv.value());
  }
  const auto tgt = torch::rand({2, 3, 64, 208}) * 2 - 1, src = torch::rand({2, 12, 64, 208}) * 2 - 1;
  const auto a = diff->forward(tgt, src).pose, b = frames->forward(tgt, src).pose;
  EXPECT_GT(a.abs().max().item<double>(), 1e-4);
  EXPECT_LT((a - b).abs().max().item<double>(), 1e-5 * a.abs().max().item<double>() + 1e-7);
  // The exported module computes the same differences.
  const auto scripted = round_trip(script_posexpnet(diff)).forward({tgt, src}).toTensor();
  EXPECT_LT((scripted - a).abs().max().item<double>(), 1e-6);
}

// pose_input CostVolume: at half resolution, channel i K + ky kw + kx holds
// |target(p) - source i(p + (dx, dy))|, so a source that is the target moved by
// (3, -1) half-resolution pixels costs nothing at that shift inside the image
// (and not at the others); odd sizes round up as conv1's do; the exported
// module computes the same network.
TEST(PoseExpNet, CostVolumeFindsTheShiftBetweenFrames) {
  torch::manual_seed(5);
  const int64_t h = 16, w = 40, kw = 2 * kCostRadiusX + 1, k = kw * (2 * kCostRadiusY + 1);
  // Frames made of 2 x 2 blocks, so their half-resolution means are the blocks.
  const auto up = [](const torch::Tensor& x) { return x.repeat_interleave(2, 2).repeat_interleave(2, 3); };
  const auto tgt = torch::rand({2, 3, h, w}) * 2 - 1;
  // source 0: target(p) = source(p + (3, -1)), i.e. source(y, x) = target(y + 1, x - 3); source 1: random.
  auto s0 = torch::rand({2, 3, h, w}) * 2 - 1;
  s0.slice(2, 0, h - 1).slice(3, 3, w).copy_(tgt.slice(2, 1, h).slice(3, 0, w - 3));
  const auto s1 = torch::rand({2, 3, h, w}) * 2 - 1;
  const auto cv = photometric_cost_volume(up(tgt), up(torch::cat({s0, s1}, 1)));
  ASSERT_EQ(cv.sizes(), (std::vector<int64_t>{2, 2 * k, h, w}));
  const int64_t match = (-1 + kCostRadiusY) * kw + (3 + kCostRadiusX);
  const auto inner = [&](const torch::Tensor& c) { return c.slice(1, 1, h).slice(2, 0, w - kCostRadiusX); };
  EXPECT_LT(inner(cv.select(1, match)).abs().max().item<double>(), 1e-6);
  for (int64_t j = 0; j < k; ++j) {
    if (j != match) EXPECT_GT(inner(cv.select(1, j)).mean().item<double>(), 0.3) << j;
  }
  // One entry by hand: source 1 at pixel (5, 7) shifted by (-2, 1), away from the border.
  const int64_t j = (1 + kCostRadiusY) * kw + (-2 + kCostRadiusX);
  const double by_hand = (tgt[1].select(1, 5).select(1, 7) - s1[1].select(1, 6).select(1, 5)).abs().mean().item<double>();
  EXPECT_NEAR(cv[1][k + j][5][7].item<double>(), by_hand, 1e-6);
  EXPECT_EQ(photometric_cost_volume(torch::rand({1, 3, 9, 21}), torch::rand({1, 6, 9, 21})).sizes(),
            (std::vector<int64_t>{1, 2 * k, 5, 11}));

  torch::NoGradGuard no_grad;
  PoseExpNetOptions o;
  o.num_sources = 2;
  o.width = 0.25;
  o.explainability = false;
  o.input = PoseInput::CostVolume;
  PoseExpNet net(o);
  const auto* conv1 = net->encoder[0]->ptr(0)->as<torch::nn::Conv2d>();
  EXPECT_EQ(conv1->weight.size(1), 9);
  EXPECT_EQ(net->encoder[1]->ptr(0)->as<torch::nn::Conv2d>()->weight.size(1), conv1->weight.size(0) + 2 * k);
  // The global cost curves' path starts at zero, then moves the pose.
  const auto t0 = torch::rand({2, 3, 64, 208}) * 2 - 1, s0b = torch::rand({2, 6, 64, 208}) * 2 - 1;
  EXPECT_EQ(net->cost_pred->weight.abs().max().item<double>(), 0.0);
  const auto before = net->forward(t0, s0b).pose;
  net->cost_pred->weight.normal_(0, 0.1);
  EXPECT_GT((net->forward(t0, s0b).pose - before).abs().max().item<double>(), 1e-3);
  for (const auto& [bh, bw] : {std::pair<int64_t, int64_t>{64, 208}, {45, 151}}) {
    const auto big_t = torch::rand({2, 3, bh, bw}) * 2 - 1, big_s = torch::rand({2, 6, bh, bw}) * 2 - 1;
    const auto eager = net->forward(big_t, big_s).pose;
    const auto scripted = round_trip(script_posexpnet(net)).forward({big_t, big_s}).toTensor();
    EXPECT_GT(eager.abs().max().item<double>(), 1e-5);
    EXPECT_LT((scripted - eager).abs().max().item<double>(), 1e-6);
  }
  // With the mask decoder too, at a size that is not a multiple of 32.
  o.explainability = true;
  PoseExpNet with_masks(o);
  const auto t2 = torch::rand({1, 3, 45, 151}), s2 = torch::rand({1, 6, 45, 151});
  const auto masks = with_masks->forward(t2, s2).exp_logits;
  ASSERT_EQ(masks.size(), 4u);
  EXPECT_EQ(masks[0].sizes(), (std::vector<int64_t>{1, 4, 45, 151}));
}

// The CPU's fused cost volume (images without gradient: its 2 x 2 means,
// replicated borders and costs in one pass) is the ATen form's
// unfold, difference and channel mean to the bit, at the demo's sizes (5 and
// 7 frames, +-8 pixels) and at odd ones; with a gradient asked for, the ATen
// form runs and passes it back.
TEST(PoseExpNet, FusedCostVolumeIsTheUnfoldFormBitForBit) {
  torch::manual_seed(8);
  struct Case {
    int64_t b, n, h, w, rx;
  };
  for (const auto& c : {Case{4, 4, 64, 208, 8}, Case{4, 6, 64, 208, 8}, Case{3, 2, 45, 151, 4}, Case{1, 1, 9, 21, 1}}) {
    const auto tgt = torch::rand({c.b, 3, c.h, c.w}) * 2 - 1, src = torch::rand({c.b, 3 * c.n, c.h, c.w}) * 2 - 1;
    const auto fused = photometric_cost_volume(tgt, src, c.rx);
    const auto reference =
        photometric_cost_volume(tgt.clone().requires_grad_(true), src.clone().requires_grad_(true), c.rx);
    ASSERT_TRUE(reference.requires_grad());
    ASSERT_FALSE(fused.requires_grad());
    ASSERT_EQ(fused.sizes(), reference.sizes());
    EXPECT_TRUE(torch::equal(fused, reference.detach())) << c.n << " sources at " << c.h << " x " << c.w << ": "
                                                        << (fused - reference).abs().max().item<double>();
  }
  const auto t = torch::rand({1, 3, 16, 40}, torch::requires_grad()), s = torch::rand({1, 6, 16, 40});
  photometric_cost_volume(t, s).sum().backward();
  EXPECT_GT(t.grad().abs().sum().item<double>(), 0.0);
}

// PoseExpNet's conv2 over [conv1's features, the cost volume] computes the
// input gradient for the features alone: the same forward and weight and
// bias gradients as the module's convolution over the concatenation, bit for
// bit; the features' gradient to float rounding and, in float64, the
// finite differences'; and the network's output is the no-grad path's.
TEST(PoseExpNet, CostVolumeGetsNoInputGradientAndConv2IsTheModulesConvolution) {
  torch::manual_seed(12);
  namespace F = torch::nn::functional;
  for (const bool with_bias : {true, false}) {
    const auto head = torch::randn({4, 4, 32, 104}, torch::requires_grad());
    const auto tail = torch::rand({4, 357, 32, 104});
    const auto weight = (torch::randn({8, 361, 5, 5}) * 0.05).requires_grad_(true);
    const auto bias = with_bias ? torch::randn({8}, torch::requires_grad()) : torch::Tensor();
    const auto upstream = torch::randn({4, 8, 16, 52});
    const auto ours = conv2d_head_grad(head, tail, weight, bias, 2, 2);
    const auto h2 = head.detach().clone().requires_grad_(true), w2 = weight.detach().clone().requires_grad_(true);
    const auto b2 = with_bias ? bias.detach().clone().requires_grad_(true) : torch::Tensor();
    const auto module_form =
        F::conv2d(torch::cat({h2, tail}, 1), w2, F::Conv2dFuncOptions().bias(b2).stride(2).padding(2));
    ASSERT_TRUE(torch::equal(ours, module_form)) << (ours - module_form).abs().max().item<double>();
    (ours * upstream).sum().backward();
    (module_form * upstream).sum().backward();
    EXPECT_TRUE(torch::equal(weight.grad(), w2.grad())) << (weight.grad() - w2.grad()).abs().max().item<double>();
    if (with_bias) EXPECT_TRUE(torch::equal(bias.grad(), b2.grad()));
    EXPECT_GT(head.grad().abs().max().item<double>(), 0.1);
    EXPECT_LT((head.grad() - h2.grad()).abs().max().item<double>(), 1e-5 * h2.grad().abs().max().item<double>());
  }
  const auto tail = torch::rand({2, 3, 7, 9}, torch::kDouble);
  const double err = sfm::testing::max_gradient_error(
      [&](const std::vector<torch::Tensor>& in) {
        return (conv2d_head_grad(in[0], tail, in[1], in[2], 2, 1) * torch::linspace(-1, 2, 20, torch::kDouble).view({1, 1, 4, 5}))
            .sum();
      },
      {torch::randn({2, 2, 7, 9}), torch::randn({1, 5, 3, 3}), torch::randn({1})}, 200);
  EXPECT_LT(err, 1e-7);
  EXPECT_THROW(conv2d_head_grad(torch::randn({1, 2, 7, 9}), tail.narrow(0, 0, 1).to(torch::kFloat).requires_grad_(true),
                                torch::randn({1, 5, 3, 3}), {}, 2, 1),
               c10::Error);

  // In the network: with a gradient, the same pose and masks as without.
  PoseExpNetOptions o;
  o.num_sources = 4;
  o.width = 0.25;
  o.input = PoseInput::CostVolume;
  o.cost_radius = 8;
  PoseExpNet net(o);
  const auto tgt = torch::rand({2, 3, 64, 208}) * 2 - 1, src = torch::rand({2, 12, 64, 208}) * 2 - 1;
  const auto trained = net->forward(tgt, src);
  ASSERT_TRUE(trained.pose.requires_grad());
  torch::Tensor plain;
  {
    torch::NoGradGuard no_grad;
    plain = net->forward(tgt, src).pose;
  }
  EXPECT_TRUE(torch::equal(trained.pose.detach(), plain));
  trained.pose.sum().backward();
  EXPECT_GT(net->encoder[0]->ptr<torch::nn::Conv2dImpl>(0)->weight.grad().abs().sum().item<double>(), 0.0);
}

// model.cost_radius widens the volume: a shift of 6 half-resolution pixels,
// beyond the default reach of 4, is the wider volume's zero-cost channel, and
// the network and its TorchScript export take the wider volume alike.
TEST(PoseExpNet, WiderCostVolumeReachesLargerTurns) {
  torch::manual_seed(6);
  const int64_t h = 8, w = 40, r = 7, kw = 2 * r + 1, k = kw * (2 * kCostRadiusY + 1);
  const auto up = [](const torch::Tensor& x) { return x.repeat_interleave(2, 2).repeat_interleave(2, 3); };
  const auto tgt = torch::rand({1, 3, h, w}) * 2 - 1;
  auto src = torch::rand({1, 3, h, w}) * 2 - 1;
  src.slice(3, 6, w).copy_(tgt.slice(3, 0, w - 6));  // target(p) = source(p + (6, 0))
  const auto cv = photometric_cost_volume(up(tgt), up(src), r);
  ASSERT_EQ(cv.sizes(), (std::vector<int64_t>{1, k, h, w}));
  const auto inner = cv.slice(3, 0, w - r).mean({0, 2, 3});  // [K]
  EXPECT_EQ(inner.argmin().item<int64_t>(), kCostRadiusY * kw + 6 + r);
  EXPECT_LT(inner[kCostRadiusY * kw + 6 + r].item<double>(), 1e-6);
  // The default volume has no channel for it: its best shift costs as a random one.
  const auto narrow = photometric_cost_volume(up(tgt), up(src)).slice(3, 0, w - kCostRadiusX).mean({0, 2, 3});
  EXPECT_GT(narrow.min().item<double>(), 0.3);

  torch::NoGradGuard no_grad;
  PoseExpNetOptions o;
  o.num_sources = 4;
  o.width = 0.25;
  o.explainability = false;
  o.input = PoseInput::CostVolume;
  o.cost_radius = r;
  PoseExpNet net(o);
  EXPECT_EQ(net->cost_pred->weight.size(1), 4 * k);
  net->cost_pred->weight.normal_(0, 0.1);
  const auto t = torch::rand({2, 3, 64, 208}) * 2 - 1, s = torch::rand({2, 12, 64, 208}) * 2 - 1;
  const auto eager = net->forward(t, s).pose;
  const auto scripted = round_trip(script_posexpnet(net)).forward({t, s}).toTensor();
  EXPECT_LT((scripted - eager).abs().max().item<double>(), 1e-6);
  o.cost_radius = 0;
  EXPECT_THROW(PoseExpNet{o}, c10::Error);
}

}  // namespace
}  // namespace sfm::models

namespace sfm::models {
namespace {

// The sub-pixel form of upconv_relu's transposed convolution is the same
// function as ConvTranspose2d, in value and in the gradients of the input,
// weight and bias, for every kernel the networks use (DispNet's 3, the mask
// decoder's 5 and 7), odd and even map sizes, with and without a bias.
TEST(UpConv, SubpixelFormEqualsTheTransposedConvolutionAndItsGradients) {
  torch::manual_seed(3);
  for (const int64_t k : {3, 5, 7}) {
    for (const bool with_bias : {true, false}) {
      for (const auto& hw : std::vector<std::pair<int64_t, int64_t>>{{5, 7}, {8, 26}, {1, 3}}) {
        const auto dbl = torch::TensorOptions().dtype(torch::kFloat64);
        const auto x = torch::randn({2, 6, hw.first, hw.second}, dbl).requires_grad_();
        const auto w = torch::randn({6, 5, k, k}, dbl).requires_grad_();
        const auto b = with_bias ? torch::randn({5}, dbl).requires_grad_() : torch::Tensor();
        const auto want = torch::conv_transpose2d(x, w, b, 2, (k - 1) / 2, 1);
        const auto got = conv_transpose_subpixel(x, w, b);
        ASSERT_EQ(got.sizes(), want.sizes()) << "k " << k;
        ASSERT_EQ(got.size(2), 2 * hw.first);
        EXPECT_LT((got - want).abs().max().item<double>(), 1e-12) << "k " << k;
        const auto g = torch::randn_like(want);
        std::vector<torch::Tensor> inputs{x, w};
        if (with_bias) inputs.push_back(b);
        const auto dw = torch::autograd::grad({want}, inputs, {g});
        const auto dg = torch::autograd::grad({got}, inputs, {g});
        for (size_t i = 0; i < inputs.size(); ++i) {
          EXPECT_LT((dg[i] - dw[i]).abs().max().item<double>(), 1e-10) << "k " << k << " input " << i;
        }
      }
    }
  }
}

// Through the block: upconv_forward takes the sub-pixel path on CPU maps of
// kSubpixelMinArea pixels or more and the module below that, and both give
// the module's output with its batch norm and ReLU.
TEST(UpConv, BlockForwardMatchesTheModuleAboveAndBelowTheAreaThreshold) {
  torch::NoGradGuard no_grad;
  for (const bool bn : {false, true}) {
    auto block = upconv_relu(8, 4, 3, bn);
    block->eval();
    for (const auto& hw : std::vector<std::pair<int64_t, int64_t>>{{2, 6}, {16, 52}}) {
      const auto x = torch::randn({2, 8, hw.first, hw.second});
      const auto want = block->forward(x.clone());
      const auto got = upconv_forward(block, x);
      ASSERT_EQ(got.sizes(), want.sizes());
      EXPECT_LT((got - want).abs().max().item<double>(), 1e-5);
      EXPECT_GT(want.abs().max().item<double>(), 0.1);
      EXPECT_EQ((got == 0).sum().item<int64_t>() > 0, true);  // the ReLU is applied
    }
  }
}

}  // namespace
}  // namespace sfm::models
