#include "sfmlearner/synth/synth.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>
#include <array>
#include <thread>
#include <unordered_map>

#include <unistd.h>

#include <spdlog/spdlog.h>

#include "sfmlearner/core/error.h"
#include "sfmlearner/core/parallel.h"
#include "sfmlearner/core/text_io.h"
#include "sfmlearner/synth/kitti_writers.h"

namespace sfm::synth {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Vector3d;

namespace {

constexpr double kCameraHeight = 1.65;  // KITTI camera 0 above the road
constexpr double kSidewalk = 3.0;       // sidewalks 3 m wide beyond the road's edges
constexpr double kMaxDepth = 255.99;    // 16-bit PNG at 1/256 m

// ---------------------------------------------------------------- the rig --

Matrix4d rigid(const std::vector<double>& R, const std::vector<double>& T) {
  Matrix4d m = Matrix4d::Identity();
  for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = R[i];
  for (int i = 0; i < 3; ++i) m(i, 3) = T[i];
  return m;
}

// ------------------------------------------------------------- noise --------

uint32_t hash3(int32_t x, int32_t y, uint32_t seed) {
  uint32_t h = seed * 0x9E3779B1u ^ static_cast<uint32_t>(x) * 0x85EBCA77u ^ static_cast<uint32_t>(y) * 0xC2B2AE3Du;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  h *= 0x297A2D39u;
  h ^= h >> 15;
  return h;
}

double lattice(int32_t x, int32_t y, uint32_t seed) { return (hash3(x, y, seed) & 0xFFFFFF) / 16777215.0; }

// Smooth value noise in [0, 1] with unit lattice spacing.
double value_noise(double x, double y, uint32_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int32_t ix = static_cast<int32_t>(fx), iy = static_cast<int32_t>(fy);
  const double tx = x - fx, ty = y - fy;
  const double sx = tx * tx * (3 - 2 * tx), sy = ty * ty * (3 - 2 * ty);
  const double a = lattice(ix, iy, seed), b = lattice(ix + 1, iy, seed);
  const double c = lattice(ix, iy + 1, seed), d = lattice(ix + 1, iy + 1, seed);
  return (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy;
}

// Band-limited fractal detail, zero-mean, of about unit standard deviation
// where every octave is resolved: octaves from `wavelength` down, each 0.8 of
// the last in amplitude (fine grain, as asphalt, brick and foliage have); an
// octave is whole above 8 pixel footprints and fades out by 4, so textures
// never alias and bilinear resampling (the warp) reproduces them.
double detail(double u, double v, double wavelength, double footprint, uint32_t seed) {
  double sum = 0, norm = 0, amp = 1, lambda = wavelength;
  for (int k = 0; k < 7; ++k) {
    const double fade = std::clamp((lambda / std::max(footprint, 1e-9) - 4.0) / 4.0, 0.0, 1.0);
    sum += amp * fade * (value_noise(u / lambda, v / lambda, seed + 104729u * k + 3) - 0.5);
    norm += amp * amp;
    amp *= 0.8;
    lambda *= 0.5;
  }
  return sum / (0.2 * std::sqrt(norm));
}

// Albedo `base` with relative contrast `c` of detail, kept in a printable range.
Vector3d textured(const Vector3d& base, double c, double d) { return base * std::clamp(1 + c * d, 0.2, 2.0); }

// Anti-aliased coverage of |x| < half_width for a sample of size footprint;
// the edge ramps over two footprints so bilinear resampling reproduces it.
double band(double x, double half_width, double footprint) {
  return std::clamp((half_width - std::abs(x)) / std::max(2 * footprint, 1e-6) + 0.5, 0.0, 1.0);
}

// Anti-aliased periodic rectangle wave: fraction `duty` of each period is 1.
double pulse(double x, double period, double duty, double footprint) {
  if (footprint > 0.25 * period) return duty;  // unresolvable: its mean
  const double p = x / period - std::floor(x / period);
  const double a = band(p * period - duty * period / 2, duty * period / 2, footprint);
  const double b = band((p - 1) * period - duty * period / 2, duty * period / 2, footprint);
  return std::max(a, b);
}

// -------------------------------------------------------------- scene -------

enum Material : uint8_t { kBuilding, kCar, kCarCabin, kPole, kTrunk, kCrown, kWall };

struct Box {
  Vector3d center;   // world
  Matrix3d R;        // world_from_box (columns: box x = along the road, y = down, z = lateral)
  Vector3d half;     // half extents in the box frame
  Material material;
  Vector3d color;    // base albedo
  uint32_t seed;
  double radius;     // bounding sphere
};

struct MovingCar {
  double s0, speed, lateral;  // arc length at frame 0, m per frame, offset from the centre line
  Box body, cabin;            // shapes at the origin (centres relative to the car's ground point)
  // A car leading us in our lane instead: its gap ahead of the camera's arc
  // length wanders over 7-35 m, and now and then it drives off (out of sight).
  bool leads = false;
  double gap_period = 0, gap_phase = 0, away_period = 0, away_phase = 0;
  double arc_at(double ego_arc, double frame) const {
    if (!leads) return s0 + speed * frame;
    const double gap = 21 + 14 * std::sin(2 * M_PI * frame / gap_period + gap_phase);
    const double present = std::clamp((std::sin(2 * M_PI * frame / away_period + away_phase) + 0.3) * 3, 0.0, 1.0);
    return ego_arc + gap + (1 - present) * 200;
  }
};

// The camera path, resampled every metre with extensions before and after,
// for placing objects and for road coordinates (arc length, lateral offset).
struct Path {
  std::vector<Vector3d> p;       // ground point under camera 0
  std::vector<Vector3d> fwd;     // unit horizontal tangent
  std::vector<double> s;         // arc length (0 at frame 0)

  static int64_t key(int64_t a, int64_t b) { return a * 1000003LL + b; }

  void build(const std::vector<Matrix4d>& poses) {
    std::vector<Vector3d> raw;
    for (const auto& T : poses) raw.push_back(T.topRightCorner<3, 1>() + Vector3d(0, kCameraHeight, 0));
    // Extend 30 m behind and 100 m ahead along the end directions.
    auto dir = [&](size_t a, size_t b) {
      Vector3d d = raw[b] - raw[a];
      d.y() = 0;
      if (d.norm() < 1e-6) {
        const Matrix4d& T = poses[a];
        d = T.topLeftCorner<3, 3>() * Vector3d(0, 0, 1);
        d.y() = 0;
      }
      return d.normalized();
    };
    const size_t n = raw.size();
    const Vector3d d0 = n > 1 ? dir(0, std::min<size_t>(n - 1, 3)) : dir(0, 0);
    const Vector3d d1 = n > 1 ? dir(n > 4 ? n - 4 : 0, n - 1) : d0;
    std::vector<Vector3d> dense;
    for (int k = 30; k >= 1; --k) dense.push_back(raw.front() - d0 * k);
    for (const auto& q : raw) {
      if (!dense.empty() && (q - dense.back()).norm() < 0.05) continue;
      dense.push_back(q);
    }
    for (int k = 1; k <= 100; ++k) dense.push_back(raw.back() + d1 * k);
    // Resample every 0.5 m.
    std::vector<Vector3d> pts{dense.front()};
    double carry = 0;
    for (size_t i = 1; i < dense.size(); ++i) {
      Vector3d a = dense[i - 1];
      const Vector3d b = dense[i];
      double len = (b - a).norm();
      double t = 0.5 - carry;
      while (t <= len) {
        pts.push_back(a + (b - a) * (t / len));
        t += 0.5;
      }
      carry = len - (t - 0.5);
    }
    p = pts;
    s.resize(p.size());
    fwd.resize(p.size());
    // Arc length measured from the sample nearest to frame 0.
    size_t origin = 0;
    double best = 1e18;
    for (size_t i = 0; i < p.size(); ++i) {
      const double dd = (p[i] - raw.front()).norm();
      if (dd < best) best = dd, origin = i;
    }
    for (size_t i = 0; i < p.size(); ++i) {
      s[i] = (static_cast<double>(i) - static_cast<double>(origin)) * 0.5;
      Vector3d d = p[std::min(i + 1, p.size() - 1)] - p[i > 0 ? i - 1 : 0];
      d.y() = 0;
      fwd[i] = d.norm() > 1e-9 ? d.normalized() : Vector3d(0, 0, 1);
    }
    build_tiles();
  }

  // Nearest sample per 0.5 m cell within kReach of the path, in 16 m tiles,
  // computed once: the ground query is then one tile lookup.
  static constexpr double kCell = 0.5, kReach = 40.0;
  static constexpr int kTileCells = 32;  // 16 m tiles
  struct Tile {
    std::array<int, kTileCells * kTileCells> idx;
    std::array<float, kTileCells * kTileCells> d2;
  };
  std::unordered_map<int64_t, Tile> tiles;

  void build_tiles() {
    const double tile_size = kCell * kTileCells;
    for (size_t k = 0; k < p.size(); ++k) {
      const int64_t tx0 = static_cast<int64_t>(std::floor((p[k].x() - kReach) / tile_size));
      const int64_t tx1 = static_cast<int64_t>(std::floor((p[k].x() + kReach) / tile_size));
      const int64_t tz0 = static_cast<int64_t>(std::floor((p[k].z() - kReach) / tile_size));
      const int64_t tz1 = static_cast<int64_t>(std::floor((p[k].z() + kReach) / tile_size));
      for (int64_t tx = tx0; tx <= tx1; ++tx)
        for (int64_t tz = tz0; tz <= tz1; ++tz) {
          auto [it, fresh] = tiles.try_emplace(key(tx, tz));
          Tile& t = it->second;
          if (fresh) {
            t.idx.fill(-1);
            t.d2.fill(std::numeric_limits<float>::infinity());
          }
          for (int a = 0; a < kTileCells; ++a)
            for (int b = 0; b < kTileCells; ++b) {
              const double cx = (static_cast<double>(tx) * kTileCells + a + 0.5) * kCell;
              const double cz = (static_cast<double>(tz) * kTileCells + b + 0.5) * kCell;
              const double dx = cx - p[k].x(), dz = cz - p[k].z();
              const float d2 = static_cast<float>(dx * dx + dz * dz);
              if (d2 < t.d2[a * kTileCells + b] && d2 < kReach * kReach) {
                t.d2[a * kTileCells + b] = d2;
                t.idx[a * kTileCells + b] = static_cast<int>(k);
              }
            }
        }
    }
  }

  // Nearest path sample to a world point (x-z), or -1 beyond kReach.
  int nearest(double x, double z) const {
    const int64_t cx = static_cast<int64_t>(std::floor(x / kCell)), cz = static_cast<int64_t>(std::floor(z / kCell));
    const int64_t tx = cx >= 0 ? cx / kTileCells : (cx - kTileCells + 1) / kTileCells;
    const int64_t tz = cz >= 0 ? cz / kTileCells : (cz - kTileCells + 1) / kTileCells;
    auto it = tiles.find(key(tx, tz));
    if (it == tiles.end()) return -1;
    return it->second.idx[(cx - tx * kTileCells) * kTileCells + (cz - tz * kTileCells)];
  }

  // Road coordinates of a world point: arc length, signed lateral offset (right positive), ground y.
  // Beyond reach: grass, with the ground height left as it was.
  void road_coords(double x, double z, double& arc, double& lateral, double& ground_y) const {
    const int k = nearest(x, z);
    if (k < 0) {
      arc = x + z, lateral = 1e3;
      return;
    }
    const Vector3d& f = fwd[k];
    const Vector3d right(f.z(), 0, -f.x());
    const double dx = x - p[k].x(), dz = z - p[k].z();
    arc = s[k] + dx * f.x() + dz * f.z();
    lateral = dx * right.x() + dz * right.z();
    ground_y = p[k].y();
  }

  // Pose of a point at arc length `arc` (clamped), lateral offset `lat`: position, forward.
  void at(double arc, double lat, Vector3d& pos, Vector3d& forward) const {
    const double i0 = (arc - s.front()) / 0.5;
    const size_t i = static_cast<size_t>(std::clamp(i0, 0.0, static_cast<double>(p.size() - 1)));
    forward = fwd[i];
    const Vector3d right(forward.z(), 0, -forward.x());
    pos = p[i] + right * lat;
  }
};

Box make_box(const Vector3d& ground_point, const Vector3d& forward, const Vector3d& size, double lift,
             Material m, const Vector3d& color, uint32_t seed) {
  Box b;
  const Vector3d right(forward.z(), 0, -forward.x());
  b.R.col(0) = forward;          // box x along the road
  b.R.col(1) = Vector3d(0, 1, 0);  // box y down
  b.R.col(2) = -right;           // box z to the left (right-handed with x fwd, y down)
  if (b.R.determinant() < 0) b.R.col(2) = right;
  b.half = size / 2;
  b.center = ground_point - Vector3d(0, lift + size.y() / 2, 0);
  b.material = m;
  b.color = color;
  b.seed = seed;
  b.radius = b.half.norm();
  return b;
}

struct Scene {
  Path path;
  // The road: half-width, and how far right of its centre line the camera
  // path drives (in its own lane, as KITTI's car does).
  // The offset wanders between 0.3 and 0.75 of the half-width along the
  // drive (lane changes, parking lanes), so the kerb's distance varies.
  double road_half = 4.0, road_offset = 0.0, offset_swing = 0.0, offset_period = 100.0, offset_phase = 0.0;
  double road_offset_at(double arc) const {
    return road_offset + offset_swing * std::sin(2 * M_PI * arc / offset_period + offset_phase);
  }
  std::vector<Box> statics;
  std::vector<MovingCar> movers;
  Vector3d sun = Vector3d(-0.4, -1.0, 0.35).normalized();  // towards the sun (y down: up is -y)
  uint32_t seed = 0;

  std::vector<double> ego_arc;  // the camera's arc length at each frame

  std::vector<Box> boxes_at(int64_t frame) const {
    std::vector<Box> out = statics;
    for (const auto& m : movers) {
      Vector3d pos, f;
      path.at(m.arc_at(ego_arc[static_cast<size_t>(frame)], static_cast<double>(frame)), m.lateral, pos, f);
      for (const Box* shape : {&m.body, &m.cabin}) {
        Box b = make_box(pos, f, shape->half * 2, shape->center.y(), shape->material, shape->color, shape->seed);
        out.push_back(b);
      }
    }
    return out;
  }
};

Vector3d random_color(std::mt19937_64& rng, double lo, double hi, double sat) {
  std::uniform_real_distribution<double> u(0, 1);
  const double base = lo + (hi - lo) * u(rng);
  return Vector3d(base * (1 - sat + 2 * sat * u(rng)), base * (1 - sat + 2 * sat * u(rng)),
                  base * (1 - sat + 2 * sat * u(rng)))
      .cwiseMin(1.0);
}

Scene build_scene(const std::vector<Matrix4d>& poses, const SynthOptions& o) {
  Scene sc;
  sc.seed = static_cast<uint32_t>(o.seed * 2654435761u + 17);
  sc.path.build(poses);
  std::seed_seq seq{static_cast<uint32_t>(o.seed), static_cast<uint32_t>(o.seed >> 32), 0x5c3e5eedu};
  std::mt19937_64 rng(seq);
  std::uniform_real_distribution<double> u(0, 1);
  auto uni = [&](double a, double b) { return a + (b - a) * u(rng); };
  const double s_lo = sc.path.s.front(), s_hi = sc.path.s.back();
  uint32_t next_seed = sc.seed;
  // Streets differ in width (one lane each way to an avenue), and everything
  // beside them stands at its distance from the kerb.
  sc.road_half = uni(3.5, 6.5);
  sc.road_offset = 0.525 * sc.road_half;
  sc.offset_swing = 0.225 * sc.road_half;
  sc.offset_period = uni(80, 200);
  sc.offset_phase = uni(0, 2 * M_PI);
  sc.ego_arc.push_back(0);
  for (size_t i = 1; i < poses.size(); ++i) {
    Vector3d d = poses[i].topRightCorner<3, 1>() - poses[i - 1].topRightCorner<3, 1>();
    d.y() = 0;
    sc.ego_arc.push_back(sc.ego_arc.back() + d.norm());
  }

  // The box footprint must not come within `need` metres of any path sample.
  auto clear_of_path = [&](const Box& b, double need) {
    for (const auto& q : sc.path.p) {
      const Vector3d d = b.R.transpose() * (q - b.center);
      const double ex = std::max(0.0, std::abs(d.x()) - b.half.x()), ez = std::max(0.0, std::abs(d.z()) - b.half.z());
      if (std::hypot(ex, ez) < need) return false;
    }
    return true;
  };
  const double roadside = sc.road_half - sc.road_offset - sc.offset_swing + 0.6;  // beside the road
  auto place = [&](double s, double lat, const Vector3d& size, double lift, Material m, const Vector3d& color) {
    Vector3d pos, f;
    sc.path.at(s, lat, pos, f);
    Box b = make_box(pos, f, size, lift, m, color, ++next_seed);
    if (!clear_of_path(b, roadside)) return false;
    sc.statics.push_back(b);
    return true;
  };

  for (int side : {-1, 1}) {
    // Lateral offsets below are written for a kerb 4 m from the path; this side's kerb is `kerb` away.
    auto kerb = [&](double arc) {
      const double off = sc.road_offset_at(arc);
      return side > 0 ? sc.road_half - off : sc.road_half + off;
    };
    auto shift = [&](double arc) { return kerb(arc) - 4.0; };
    // Buildings with gaps; trees, poles, walls in the gaps; parked cars along
    // the kerb. The street changes character every 30..90 m (a district: how
    // far back and how tall the buildings stand, how many there are), so the
    // depth layout of a view is not the same along a drive or across drives.
    struct District {
      double until, setback_lo, setback_hi, p_building, height_hi;
      bool hedge;  // a hedge or fence along the kerb, hiding what stands behind it
    } district{};
    auto new_district = [&](double from) {
      const double kind = u(rng);
      if (kind < 0.2) district = {from + uni(30, 90), 7.5, 9.5, 0.95, 24, false};          // a narrow canyon
      else if (kind < 0.5) district = {from + uni(30, 90), 9.5, 13.0, 0.8, 18, false};     // a street of buildings
      else if (kind < 0.8) district = {from + uni(30, 90), 14.0, 28.0, 0.6, 24, false};    // set back, larger
      else district = {from + uni(30, 90), 30.0, 60.0, 0.3, 30, false};                   // open ground, far blocks
      district.hedge = u(rng) < 0.3;
    };
    double s = s_lo + uni(0, 6);
    new_district(s - uni(0, 40));
    while (s < s_hi) {
      if (s > district.until) new_district(s);
      const double len = uni(8, 22);
      if (u(rng) < district.p_building) {
        const double depth = uni(6, 12), height = uni(6, district.height_hi),
                     setback = uni(district.setback_lo, district.setback_hi);
        place(s + len / 2, side * (shift(s + len / 2) + setback + depth / 2), Vector3d(len, height, depth), 0, kBuilding,
              random_color(rng, 0.35, 0.75, 0.25));
      } else {
        place(s + len / 2, side * (shift(s + len / 2) + uni(8.0, 9.0)), Vector3d(len, uni(1.0, 2.5), 0.35), 0, kWall,
              random_color(rng, 0.45, 0.7, 0.08));
      }
      const double gap = uni(2, 9);
      if (district.hedge) {
        const double depth = uni(0.6, 1.5);
        place(s + (len + gap) / 2, side * (kerb(s + (len + gap) / 2) + uni(0.4, 1.2) + depth / 2), Vector3d(len + gap, uni(1.2, 3.0), depth),
              0, kCrown, random_color(rng, 0.22, 0.4, 0.1).cwiseProduct(Vector3d(0.6, 1.2, 0.5)));
      }
      s += len;
      if (gap > 4 && u(rng) < 0.8) {
        const double ts = s + gap / 2, tl = side * (shift(ts) + uni(7.0, 8.5));
        place(ts, tl, Vector3d(0.35, uni(2.2, 3.2), 0.35), 0, kTrunk, Vector3d(0.35, 0.25, 0.15));
        place(ts, tl, Vector3d(uni(2.5, 3.5), uni(2.5, 3.5), uni(2.5, 3.5)), uni(2.0, 2.8), kCrown,
              random_color(rng, 0.25, 0.45, 0.1).cwiseProduct(Vector3d(0.6, 1.2, 0.5)));
      }
      s += gap;
    }
    for (double ps = s_lo + uni(0, 20); ps < s_hi; ps += uni(14, 30)) {
      place(ps, side * (shift(ps) + 6.3), Vector3d(0.22, uni(4.5, 6.5), 0.22), 0, kPole, Vector3d(0.55, 0.55, 0.58));
    }
    for (double cs = s_lo + uni(0, 10); cs < s_hi; cs += uni(5.5, 16)) {
      if (u(rng) < 0.45) continue;
      const Vector3d color = random_color(rng, 0.2, 0.9, 0.6);
      const double lat = side * (shift(cs) + uni(5.0, 5.4));
      if (u(rng) < 0.2) {  // a van or a small truck
        place(cs, side * (shift(cs) + uni(5.2, 5.6)), Vector3d(uni(5.0, 7.0), uni(2.0, 2.8), 2.1), 0.3, kCar, color);
      } else if (place(cs, lat, Vector3d(4.2, 0.9, 1.8), 0.25, kCar, color)) {
        place(cs - 0.3, lat, Vector3d(2.2, 0.55, 1.6), 1.15, kCarCabin, color * 0.5);
      }
    }
  }
  for (int i = 0; i < o.moving_cars; ++i) {
    MovingCar m;
    if (i == 1) {  // the second is a car ahead of us in our lane
      m.leads = true;
      m.lateral = 0;
      m.gap_period = uni(60, 150), m.gap_phase = uni(0, 2 * M_PI);
      m.away_period = uni(150, 300), m.away_phase = uni(0, 2 * M_PI);
    }
    // The others: oncoming traffic in the middle of the other half of the road.
    if (!m.leads) m.lateral = -(sc.road_offset + sc.road_half / 2);
    m.speed = -uni(0.6, 1.4);
    m.s0 = uni(30, 120) + 40.0 * i;
    const Vector3d color = random_color(rng, 0.3, 0.9, 0.6);
    m.body = make_box(Vector3d::Zero(), Vector3d(0, 0, 1), Vector3d(4.2, 0.9, 1.8), 0.25, kCar, color, ++next_seed);
    m.body.center = Vector3d(0, 0.25, 0);  // lift
    m.cabin = make_box(Vector3d::Zero(), Vector3d(0, 0, 1), Vector3d(2.2, 0.55, 1.6), 1.15, kCarCabin, color * 0.5,
                       ++next_seed);
    m.cabin.center = Vector3d(0, 1.15, 0);
    sc.movers.push_back(m);
  }
  if (o.waiting_cars > 0) {
    // Cars standing in the other lane, as in a queue at a light: static
    // obstacles ahead near the middle of the view, which the kerbs' parked
    // cars never are. A generator of their own, so the rest of the scene is
    // the same as without them.
    std::seed_seq wseq{static_cast<uint32_t>(o.seed), 0x3a17c0deu};
    std::mt19937_64 wrng(wseq);
    auto wu = [&](double a, double b) { return a + (b - a) * u(wrng); };
    const double frames = static_cast<double>(poses.size());
    for (double cs = s_lo + wu(0, 100 / o.waiting_cars); cs < s_hi;
         cs += std::max(6.0, wu(0.5, 1.5) * 100 / o.waiting_cars)) {  // 6 m: a car's length and a gap
      // Not where an oncoming car drives in this lane during the drive.
      bool crossed = false;
      for (const auto& m : sc.movers) {
        const double a = m.s0, b = m.s0 + m.speed * (frames - 1);
        if (!m.leads && cs > std::min(a, b) - 5 && cs < std::max(a, b) + 5) crossed = true;
      }
      if (crossed) continue;
      const double lat = -(sc.road_offset_at(cs) + sc.road_half * wu(0.4, 0.6));
      Vector3d pos, f;
      sc.path.at(cs, lat, pos, f);
      const Vector3d color = random_color(wrng, 0.2, 0.9, 0.6);
      Box body = make_box(pos, f, Vector3d(4.2, 0.9, 1.8), 0.25, kCar, color, ++next_seed);
      // Never on the camera's path (a turn can bring the other lane across it).
      if (!clear_of_path(body, 1.6)) continue;
      sc.statics.push_back(body);
      Vector3d cpos, cf;
      sc.path.at(cs - 0.3, lat, cpos, cf);
      sc.statics.push_back(make_box(cpos, cf, Vector3d(2.2, 0.55, 1.6), 1.15, kCarCabin, color * 0.5, ++next_seed));
    }
  }
  return sc;
}

// ------------------------------------------------------------ ray casting ---

struct Hit {
  double t = std::numeric_limits<double>::infinity();  // along the ray
  int id = -2;        // box index, -1 ground, -2 sky
  int face = 0;       // box face axis (0..2) with sign in face sign
  double u = 0, v = 0;  // surface coordinates in metres
  Vector3d n = Vector3d::Zero();
};

bool intersect_box(const Box& b, const Vector3d& o, const Vector3d& d, double t_max, Hit& hit, int id) {
  const Vector3d lo = b.R.transpose() * (o - b.center), ld = b.R.transpose() * d;
  double t0 = 1e-4, t1 = t_max;
  int axis = -1;
  double sign = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(ld[a]) < 1e-12) {
      if (std::abs(lo[a]) > b.half[a]) return false;
      continue;
    }
    double ta = (-b.half[a] - lo[a]) / ld[a], tb = (b.half[a] - lo[a]) / ld[a];
    double s = -1;
    if (ta > tb) std::swap(ta, tb), s = 1;
    if (ta > t0) t0 = ta, axis = a, sign = s;
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  if (axis < 0) return false;  // origin inside the box
  hit.t = t0;
  hit.id = id;
  hit.face = axis;
  Vector3d local_n = Vector3d::Zero();
  local_n[axis] = sign;
  hit.n = b.R * local_n;
  const Vector3d p = lo + ld * t0;
  // Surface coordinates: horizontal along the face and height from the bottom.
  if (axis == 1) {
    hit.u = p.x() + b.half.x();
    hit.v = p.z() + b.half.z();
  } else {
    hit.u = (axis == 0 ? p.z() + b.half.z() : p.x() + b.half.x());
    hit.v = b.half.y() - p.y();
  }
  return true;
}

struct GroundHit {
  double t, arc, lateral;
};

// ground_y: the ground height under the ray's origin (the caller's cache).
bool intersect_ground(const Path& path, const Vector3d& o, const Vector3d& d, double ground_y, GroundHit& g) {
  double arc, lat, gy = ground_y;
  double t = 0;
  if (d.y() < 0.05) {
    // Near the horizon (and above it, where the road ahead climbs): march
    // out until the ray is below the ground, then bisect.
    auto below = [&](double tt) {
      const Vector3d p = o + d * tt;
      double a, l, y = gy;
      path.road_coords(p.x(), p.z(), a, l, y);
      gy = y;
      return p.y() >= y;
    };
    // Such a ray is still more than 0.6 m above the ground 20 m out (grades
    // change by under 0.15 % per metre), so the march starts there.
    double lo = 0, hi = 20.0;
    while (!below(hi)) {
      lo = hi;
      hi *= 1.2;
      if (hi > 2000) return false;
    }
    for (int it = 0; it < 14; ++it) {
      const double mid = 0.5 * (lo + hi);
      (below(mid) ? hi : lo) = mid;
    }
    t = hi;
    const Vector3d p = o + d * t;
    path.road_coords(p.x(), p.z(), arc, lat, gy);
    g = {t, arc, lat};
    return true;
  }
  // The ground follows the path's height; iterate the plane intersection.
  for (int it = 0; it < 3; ++it) {
    t = (gy - o.y()) / d.y();
    if (t <= 0) return false;
    const Vector3d p = o + d * t;
    path.road_coords(p.x(), p.z(), arc, lat, gy);
  }
  if (t > 2000) return false;
  g = {t, arc, lat};
  return true;
}

// Albedo of a surface point; footprint = the sample's size in metres there.
// Every surface carries detail at the scales a training size resolves (a
// KITTI frame is textured almost everywhere: asphalt grain, paving, foliage,
// brick, parked cars), so the photometric error constrains depth inside
// surfaces and not only at their edges.
Vector3d ground_albedo(const GroundHit& g, double footprint, const Scene& scene) {
  const uint32_t seed = scene.seed;
  const double road_half = scene.road_half;
  const double a = std::abs(g.lateral + scene.road_offset_at(g.arc));  // from the road's centre line
  const double patches = detail(g.arc, g.lateral, 7.0, footprint, seed + 5);  // repairs, wet and dry patches
  if (a < road_half) {
    const Vector3d asphalt = textured(Vector3d::Constant(0.3), 0.35, detail(g.arc, g.lateral, 1.2, footprint, seed + 11));
    Vector3d c = textured(asphalt, 0.15, patches);
    // Dashed centre line, solid edge lines.
    const double dash = band(g.lateral + scene.road_offset_at(g.arc), 0.075, footprint) * pulse(g.arc, 6.0, 0.5, footprint);
    const double edge = band(a - (road_half - 0.25), 0.1, footprint);
    const double mark = std::max(dash, edge);
    return c * (1 - mark) + Vector3d(0.85, 0.85, 0.8) * mark;
  }
  if (a < road_half + kSidewalk) {
    const double tiles = std::min(pulse(g.arc, 0.6, 0.93, footprint), pulse(a, 0.6, 0.93, footprint));
    return textured(Vector3d(0.5, 0.48, 0.45) * (0.7 + 0.3 * tiles), 0.3,
                    detail(g.arc, g.lateral, 0.8, footprint, seed + 23) + 0.5 * patches);
  }
  return textured(Vector3d(0.22, 0.34, 0.14), 0.45, detail(g.arc, g.lateral, 1.5, footprint, seed + 37) + 0.5 * patches);
}

Vector3d box_albedo(const Box& b, const Hit& h, double footprint) {
  const double n = detail(h.u, h.v, 1.0, footprint, b.seed);
  switch (b.material) {
    case kBuilding: {
      if (h.face == 1) return textured(b.color * 0.7, 0.3, n);  // roof
      const double win = pulse(h.u - 0.8, 3.0, 0.45, footprint) * pulse(h.v - 1.2, 3.4, 0.5, footprint) *
                         (h.v > 1.0 ? 1.0 : 0.0);
      const Vector3d wall = textured(b.color, 0.35, n + 0.5 * detail(h.u, h.v, 5.0, footprint, b.seed + 9));
      return wall * (1 - win) + textured(Vector3d(0.12, 0.15, 0.2), 0.4, n) * win;
    }
    case kCar:
      return textured(b.color * 0.9, 0.25, detail(h.u, h.v, 0.6, footprint, b.seed));
    case kCarCabin:
      return textured(Vector3d(0.12, 0.14, 0.17) + b.color * 0.15, 0.35, detail(h.u, h.v, 0.5, footprint, b.seed));
    case kPole:
      return textured(b.color, 0.3, n);
    case kTrunk:
      return textured(b.color, 0.4, detail(h.u, h.v, 0.4, footprint, b.seed));
    case kCrown:
      return textured(b.color * 1.1, 0.55, detail(h.u, h.v, 0.6, footprint, b.seed + 5));
    case kWall:
      return textured(b.color, 0.4, detail(h.u, h.v, 0.7, footprint, b.seed));
  }
  return b.color;
}

Vector3d sky_color(const Vector3d& d) {
  const double up = std::clamp(-d.normalized().y(), 0.0, 1.0);
  return Vector3d(0.78, 0.85, 0.95) * (1 - up) + Vector3d(0.35, 0.55, 0.9) * up;
}

struct View {
  Matrix3d R;   // world_from_cam rotation
  Vector3d o;   // camera centre in the world
  Matrix3d Kinv;
  double f;     // focal length in pixels (footprint)
  int width, height;
};

struct Caster {
  const Scene& scene;
  const std::vector<Box>& boxes;
  const View& view;
  double light;
  // Candidate boxes per 16 x 16 tile.
  int tiles_x = 0, tiles_y = 0;
  std::vector<std::vector<int>> tiles;

  double ground_y = kCameraHeight;

  Caster(const Scene& s, const std::vector<Box>& b, const View& v, double light_gain)
      : scene(s), boxes(b), view(v), light(light_gain) {
    double arc, lat;
    scene.path.road_coords(v.o.x(), v.o.z(), arc, lat, ground_y);
    tiles_x = (v.width + 15) / 16;
    tiles_y = (v.height + 15) / 16;
    tiles.resize(static_cast<size_t>(tiles_x) * tiles_y);
    const Matrix3d Rt = v.R.transpose();
    const Matrix3d K = v.Kinv.inverse();
    for (size_t i = 0; i < boxes.size(); ++i) {
      const Box& bx = boxes[i];
      const Vector3d c = Rt * (bx.center - v.o);
      if (c.z() + bx.radius < 0.05 || c.norm() - bx.radius > 400) continue;
      double x0 = 0, x1 = v.width, y0 = 0, y1 = v.height;
      bool all_front = true;
      double umin = 1e18, umax = -1e18, vmin = 1e18, vmax = -1e18;
      for (int k = 0; k < 8; ++k) {
        const Vector3d corner = bx.center + bx.R * Vector3d((k & 1 ? 1 : -1) * bx.half.x(),
                                                            (k & 2 ? 1 : -1) * bx.half.y(),
                                                            (k & 4 ? 1 : -1) * bx.half.z());
        const Vector3d q = Rt * (corner - v.o);
        if (q.z() < 0.05) {
          all_front = false;
          break;
        }
        const Vector3d px = K * (q / q.z());
        umin = std::min(umin, px.x()), umax = std::max(umax, px.x());
        vmin = std::min(vmin, px.y()), vmax = std::max(vmax, px.y());
      }
      if (all_front) x0 = umin - 1, x1 = umax + 1, y0 = vmin - 1, y1 = vmax + 1;
      const int tx0 = std::max(0, static_cast<int>(std::floor(x0 / 16))), tx1 = std::min(tiles_x - 1, static_cast<int>(x1 / 16));
      const int ty0 = std::max(0, static_cast<int>(std::floor(y0 / 16))), ty1 = std::min(tiles_y - 1, static_cast<int>(y1 / 16));
      for (int ty = ty0; ty <= ty1; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx) tiles[static_cast<size_t>(ty) * tiles_x + tx].push_back(static_cast<int>(i));
    }
  }

  // Traces one ray through image point (x, y); returns the hit and its shaded colour.
  Hit trace(double x, double y, Vector3d& color, double& depth) const {
    const Vector3d dc = view.Kinv * Vector3d(x, y, 1.0);  // z = 1: t is the camera depth
    const Vector3d d = view.R * dc;
    Hit best;
    const int tx = std::clamp(static_cast<int>(x / 16), 0, tiles_x - 1), ty = std::clamp(static_cast<int>(y / 16), 0, tiles_y - 1);
    for (int i : tiles[static_cast<size_t>(ty) * tiles_x + tx]) {
      Hit h;
      if (intersect_box(boxes[i], view.o, d, best.t, h, i) && h.t < best.t) best = h;
    }
    GroundHit g{};
    const bool ground = intersect_ground(scene.path, view.o, d, ground_y, g) && g.t < best.t;
    const double dist_per_t = d.norm();
    if (ground) {
      best.t = g.t;
      best.id = -1;
      best.n = Vector3d(0, -1, 0);
    }
    if (best.id == -2) {
      color = sky_color(d);
      depth = 0;
      return best;
    }
    const double cosang = std::max(0.15, std::abs(best.n.dot(d.normalized())));
    const double footprint = best.t * dist_per_t / view.f / cosang;
    const Vector3d albedo = ground ? ground_albedo(g, footprint, scene) : box_albedo(boxes[best.id], best, footprint);
    const double shade = 0.45 + 0.55 * std::max(0.0, best.n.dot(scene.sun));
    color = (albedo * shade * light).cwiseMin(1.0);
    depth = best.t;
    return best;
  }
};

struct Rendered {
  cv::Mat image;  // CV_8UC3 BGR
  cv::Mat depth;  // CV_32F camera z, 0 = sky
};

Rendered render(const Caster& c, int ss) {
  const View& v = c.view;
  Rendered r;
  cv::Mat color(v.height, v.width, CV_32FC3);
  r.depth = cv::Mat(v.height, v.width, CV_32F);
  cv::Mat ids(v.height, v.width, CV_32S);
  for (int y = 0; y < v.height; ++y) {
    for (int x = 0; x < v.width; ++x) {
      Vector3d col;
      double depth;
      const Hit h = c.trace(x, y, col, depth);
      color.at<cv::Vec3f>(y, x) = cv::Vec3f(static_cast<float>(col.z()), static_cast<float>(col.y()), static_cast<float>(col.x()));
      r.depth.at<float>(y, x) = static_cast<float>(depth);
      ids.at<int>(y, x) = h.id * 4 + (h.id >= 0 ? h.face : 0);
    }
  }
  // Geometric edges (another surface or a depth jump next door) get ss x ss rays.
  if (ss > 1) {
    cv::Mat out = color.clone();
    for (int y = 0; y < v.height; ++y) {
      for (int x = 0; x < v.width; ++x) {
        const int id = ids.at<int>(y, x);
        const float dz = r.depth.at<float>(y, x);
        bool edge = false;
        for (int k = 0; k < 4 && !edge; ++k) {
          const int nx = x + (k == 0) - (k == 1), ny = y + (k == 2) - (k == 3);
          if (nx < 0 || ny < 0 || nx >= v.width || ny >= v.height) continue;
          const float nz = r.depth.at<float>(ny, nx);
          edge = ids.at<int>(ny, nx) != id || std::abs(nz - dz) > 0.03f * std::max(dz, nz);
        }
        if (!edge) continue;
        Vector3d sum = Vector3d::Zero();
        for (int j = 0; j < ss; ++j)
          for (int i = 0; i < ss; ++i) {
            Vector3d col;
            double depth;
            c.trace(x + (i + 0.5) / ss - 0.5, y + (j + 0.5) / ss - 0.5, col, depth);
            sum += col;
          }
        sum /= ss * ss;
        out.at<cv::Vec3f>(y, x) = cv::Vec3f(static_cast<float>(sum.z()), static_cast<float>(sum.y()), static_cast<float>(sum.x()));
      }
    }
    color = out;
  }
  color.convertTo(r.image, CV_8UC3, 255.0);
  return r;
}

// A 64-beam scanner (HDL-64E geometry: +2.0 to -24.33 degrees) in the velodyne frame.
std::vector<float> scan(const Scene& scene, const std::vector<Box>& boxes, const Matrix4d& world_from_velo) {
  std::vector<float> pts;
  const Matrix3d R = world_from_velo.topLeftCorner<3, 3>();
  const Vector3d o = world_from_velo.topRightCorner<3, 1>();
  const int beams = 64, steps = 2000;
  double ground_y = o.y() + kCameraHeight, arc, lat;
  scene.path.road_coords(o.x(), o.z(), arc, lat, ground_y);
  std::vector<int> near;
  for (size_t i = 0; i < boxes.size(); ++i)
    if ((boxes[i].center - o).norm() - boxes[i].radius < 120) near.push_back(static_cast<int>(i));
  for (int b = 0; b < beams; ++b) {
    // Two blocks of 32 lasers as the HDL-64E has: +2.0 to -8.33 degrees
    // (1/3 degree apart, the far field) and -8.83 to -24.33 (1/2 degree).
    const double el = (b < 32 ? 2.0 - 10.33 * b / 31 : -8.83 - 15.5 * (b - 32) / 31) * M_PI / 180;
    for (int a = 0; a < steps; ++a) {
      const double az = 2 * M_PI * a / steps;
      const Vector3d dv(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      const Vector3d d = R * dv;
      Hit best;
      best.t = 120;
      for (int i : near) {
        const Box& bx = boxes[i];
        const Vector3d oc = bx.center - o;
        const double tc = oc.dot(d);
        if (tc < -bx.radius || (oc - d * tc).squaredNorm() > bx.radius * bx.radius) continue;
        Hit h;
        if (intersect_box(bx, o, d, best.t, h, i) && h.t < best.t) best = h;
      }
      GroundHit g{};
      if (intersect_ground(scene.path, o, d, ground_y, g) && g.t < best.t) {
        best.t = g.t;
        best.id = -1;
      }
      if (best.id == -2 || best.t >= 120) continue;
      const Vector3d p = dv * best.t;
      const float refl = best.id == -1 ? 0.3f : 0.5f;
      pts.insert(pts.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()), refl});
    }
  }
  return pts;
}

// ------------------------------------------------------------- writing -----

cv::Mat depth_png(const cv::Mat& depth) {
  cv::Mat out(depth.size(), CV_16U);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      const float d = depth.at<float>(y, x);
      out.at<uint16_t>(y, x) = (d > 0 && d < kMaxDepth) ? static_cast<uint16_t>(std::lround(d * 256.0)) : 0;
    }
  return out;
}

}  // namespace

kitti::DriveCalib kitti_rig(int width, int height) {
  kitti::DriveCalib c;
  const double sx = width / 1242.0, sy = height / 375.0;
  const std::array<std::array<double, 12>, 4> P{{
      {7.215377e+02, 0, 6.095593e+02, 0, 0, 7.215377e+02, 1.728540e+02, 0, 0, 0, 1, 0},
      {7.215377e+02, 0, 6.095593e+02, -3.875744e+02, 0, 7.215377e+02, 1.728540e+02, 0, 0, 0, 1, 0},
      {7.215377e+02, 0, 6.095593e+02, 4.485728e+01, 0, 7.215377e+02, 1.728540e+02, 2.163791e-01, 0, 0, 1, 2.745884e-03},
      {7.215377e+02, 0, 6.095593e+02, -3.395242e+02, 0, 7.215377e+02, 1.728540e+02, 2.199936e+00, 0, 0, 1, 2.729905e-03},
  }};
  for (int i = 0; i < 4; ++i) {
    for (int k = 0; k < 12; ++k) c.cam.P_rect[i](k / 4, k % 4) = P[i][k] * (k / 4 == 0 ? sx : k / 4 == 1 ? sy : 1.0);
    c.cam.S_rect[i] = Eigen::Vector2i(width, height);
  }
  const std::vector<double> rr{9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01,
                               -4.278459e-03, 7.402527e-03, 4.351614e-03, 9.999631e-01};
  for (int i = 0; i < 9; ++i) c.cam.R_rect_00(i / 3, i % 3) = rr[i];
  c.cam_from_velo = rigid({7.533745e-03, -9.999714e-01, -6.166020e-04, 1.480249e-02, 7.280733e-04, -9.998902e-01,
                           9.998621e-01, 7.523790e-03, 1.480755e-02},
                          {-4.069766e-03, -7.631618e-02, -2.717806e-01});
  c.velo_from_imu = rigid({9.999976e-01, 7.553071e-04, -2.035826e-03, -7.854027e-04, 9.998898e-01, -1.482298e-02,
                           2.024406e-03, 1.482454e-02, 9.998881e-01},
                          {-8.086759e-01, 3.195559e-01, -7.997231e-01});
  // The files store 7 significant digits: use the rotation as written, then
  // re-orthonormalise so poses through it stay rigid.
  for (Matrix4d* m : {&c.cam_from_velo, &c.velo_from_imu}) {
    Eigen::JacobiSVD<Matrix3d> svd(m->topLeftCorner<3, 3>(), Eigen::ComputeFullU | Eigen::ComputeFullV);
    m->topLeftCorner<3, 3>() = svd.matrixU() * svd.matrixV().transpose();
  }
  Eigen::JacobiSVD<Matrix3d> svd(c.cam.R_rect_00, Eigen::ComputeFullU | Eigen::ComputeFullV);
  c.cam.R_rect_00 = svd.matrixU() * svd.matrixV().transpose();
  return c;
}

namespace {

// A seeded drive with the variety of KITTI's odometry sequences: the speed
// moves between targets in [0.25, 1] x the top speed (options.speed, m per
// frame at 10 Hz; 1.5 is KITTI's ~54 km/h) at up to 2.5 m/s^2 (at 1.5),
// braking now and then (12 % of the speed changes) to a standstill and pulling
// away at once (the stop is one to three frames: the seeded worlds measured in
// docs/EXPERIMENTS.md were drawn so); the path alternates straights, gentle
// bends and turns of 30-90 degrees taken at lower speed, over hills.
std::vector<Matrix4d> random_drive(const SynthOptions& o) {
  std::seed_seq seq{static_cast<uint32_t>(o.seed), static_cast<uint32_t>(o.seed >> 32), 0xd41ee5u};
  std::mt19937_64 rng(seq);
  std::uniform_real_distribution<double> u(0, 1);
  auto uni = [&](double a, double b) { return a + (b - a) * u(rng); };
  std::vector<Matrix4d> poses;
  const double vmax = o.speed, accel = 0.025 * o.speed / 1.5;  // m per frame, m per frame^2
  double x = 0, y = 0, z = 0, s = 0, yaw = 0, v = uni(0.3, 0.8) * vmax;
  // Hills: the road's grade is two slow waves (up to about 4 %), and the body
  // pitches with it and on its suspension, as KITTI's horizon moves.
  const double grade_a = uni(0.01, 0.03), grade_l = uni(250, 500), grade_p = uni(0, 2 * M_PI);
  const double hill_a = uni(0.003, 0.008), hill_l = uni(80, 150), hill_p = uni(0, 2 * M_PI);
  const double bob_a = uni(0.008, 0.02), bob_l = uni(30, 80), bob_p = uni(0, 2 * M_PI);
  double last_dv = 0;
  auto grade = [&](double arc) {
    return grade_a * std::sin(2 * M_PI * arc / grade_l + grade_p) + hill_a * std::sin(2 * M_PI * arc / hill_l + hill_p);
  };
  double target = v, curvature = 0, curvature_goal = 0, turn_left = 0;  // rad per metre; turn: radians to go
  int64_t speed_frames = 0, path_frames = 0, keep_pull_away = 0;  // frames the pull-away target is kept
  for (int64_t i = 0; i < o.frames; ++i) {
    // The body pitches with the grade, on its suspension (slowly, up to about
    // 1 degree) and with the acceleration (nose up when speeding up).
    const double pitch = std::atan(grade(s)) + bob_a * std::sin(2 * M_PI * static_cast<double>(i) / bob_l + bob_p) +
                         0.6 * last_dv;
    Matrix4d T = Matrix4d::Identity();
    // Rx(+pitch) turns the forward axis up (-y): uphill.
    T.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(yaw, Vector3d::UnitY()) * Eigen::AngleAxisd(pitch, Vector3d::UnitX()))
                                  .toRotationMatrix();
    T(0, 3) = x;
    T(1, 3) = y;
    T(2, 3) = z;
    poses.push_back(T);
    if (keep_pull_away > 0) {
      --keep_pull_away;
    } else if (--speed_frames <= 0) {
      speed_frames = static_cast<int64_t>(uni(15, 50));
      if (u(rng) < 0.12) {
        target = 0;  // brake to a standstill (unless the next speed change comes first)
      } else {
        target = uni(0.25, 1.0) * vmax;
      }
    }
    if (turn_left > 0) target = std::min(target, 0.55 * vmax);
    const double dv = std::clamp(target - v, -accel * uni(0.6, 1.4), accel * uni(0.6, 1.4));
    const double v_before = v;
    v = std::clamp(v + dv, 0.0, vmax);
    last_dv = v - v_before;
    if (target == 0 && v < 0.02) {
      v = 0;
      keep_pull_away = static_cast<int64_t>(uni(5, 25));
      target = uni(0.4, 1.0) * vmax;
      speed_frames = static_cast<int64_t>(uni(15, 50));
    }
    if (turn_left <= 0 && --path_frames <= 0) {
      path_frames = static_cast<int64_t>(uni(20, 60));
      const double kind = u(rng);
      const double sign = u(rng) < 0.5 ? -1 : 1;
      if (kind < 0.4) {
        curvature_goal = uni(-0.002, 0.002);  // straight
      } else if (kind < 0.75) {
        curvature_goal = sign * uni(0.005, 0.02);  // a bend
      } else {
        curvature_goal = sign * uni(0.05, 0.09);  // a turn at a junction
        turn_left = uni(M_PI / 6, M_PI / 2);
      }
    }
    // Steering changes smoothly; a turn ends when its angle is done.
    curvature += std::clamp(curvature_goal - curvature, -0.01, 0.01);
    const double dyaw = curvature * v;
    yaw += dyaw;
    if (turn_left > 0) {
      turn_left -= std::abs(dyaw);
      if (turn_left <= 0) curvature_goal = 0, path_frames = static_cast<int64_t>(uni(20, 60));
    }
    const double climb = std::atan(grade(s));
    x += v * std::cos(climb) * std::sin(yaw);
    z += v * std::cos(climb) * std::cos(yaw);
    y -= v * std::sin(climb);
    s += v;
  }
  return poses;
}

}  // namespace

std::vector<Matrix4d> make_trajectory(const SynthOptions& o) {
  std::vector<Matrix4d> poses;
  const std::string& t = o.trajectory;
  if (t == "straight" || t == "curved" || t == "stop_and_go") {
    double x = 0, z = 0, yaw = 0;
    for (int64_t i = 0; i < o.frames; ++i) {
      Matrix4d T = Matrix4d::Identity();
      T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Vector3d::UnitY()).toRotationMatrix();
      T(0, 3) = x;
      T(2, 3) = z;
      poses.push_back(T);
      double ds = o.speed;
      if (t == "stop_and_go") {
        // 30 frames moving, 10 standing, with 4-frame ramps.
        const int64_t ph = i % 40;
        ds = ph < 26 ? o.speed : ph < 30 ? o.speed * (30 - ph) / 4.0 : ph < 36 ? 0.0 : o.speed * (ph - 35) / 5.0;
      }
      if (t == "curved") yaw += ds * 0.012 * std::sin(static_cast<double>(i) * 2 * M_PI / std::max<int64_t>(o.frames, 2));
      x += ds * std::sin(yaw);
      z += ds * std::cos(yaw);
    }
    return poses;
  }
  if (t == "drive") return random_drive(o);
  const auto all = kitti::read_poses(t);
  const Matrix4d first_inv = [&] {
    if (o.first_frame < 0 || o.first_frame >= static_cast<int64_t>(all.size())) {
      throw OptionError(t + ": {first_frame} " + std::to_string(o.first_frame) + " is outside the " + std::to_string(all.size()) + " poses");
    }
    return Matrix4d(all[o.first_frame].inverse());
  }();
  for (int64_t i = 0; i < o.frames; ++i) {
    const int64_t k = o.first_frame + i * std::max<int64_t>(1, o.subsample);
    if (k >= static_cast<int64_t>(all.size())) break;
    poses.push_back(o.first_frame == 0 ? all[k] : Matrix4d(first_inv * all[k]));
  }
  return poses;
}

Matrix4d cam_from_cam0(const kitti::DriveCalib& rig, int cam) {
  Matrix4d m = Matrix4d::Identity();
  const auto& P = rig.cam.P_rect[cam];
  m.topRightCorner<3, 1>() = P.leftCols<3>().inverse() * P.col(3);
  return m;
}

SynthSummary generate(const SynthOptions& o) {
  if (o.out_dir.empty()) throw OptionError("synth: {out_dir} is required");
  if (o.frames < 1) throw OptionError("synth: {frames} must be >= 1");
  if (o.width < 32 || o.height < 32) throw OptionError("synth: {width} and {height} must be >= 32");
  if (!(o.waiting_cars >= 0 && o.waiting_cars <= 20)) throw OptionError("synth: {waiting_cars} must be in [0, 20]");
  ensure_writable_folder(o.out_dir);
  if (const int n = remove_stale_temporaries(o.out_dir, /*recursive=*/true)) {
    spdlog::info("removed {} half-written file(s) an interrupted run left in {}", n, o.out_dir);
  }
  const auto t0 = std::chrono::steady_clock::now();
  const auto poses = make_trajectory(o);  // world_from_cam0
  const auto calib = kitti_rig(o.width, o.height);
  const Scene scene = build_scene(poses, o);
  const Matrix4d cam0_from_velo = kitti::rect_cam_from_velo(calib, 0);

  const auto writer = make_kitti_writer(o);
  SynthSummary summary;
  summary.frames = static_cast<int64_t>(poses.size());
  summary.drive_dir = writer->folder();
  writer->write_drive(calib, poses);

  std::atomic<size_t> done{0};
  parallel_for(poses.size(), o.threads, [&](size_t i) {
    const auto boxes = scene.boxes_at(static_cast<int64_t>(i));
    const double light = o.lighting_change ? 1.0 + 0.15 * std::sin(2 * M_PI * static_cast<double>(i) / 60.0) : 1.0;
    for (int cam : o.cameras) {
      const Matrix4d world_from_cam = poses[i] * cam_from_cam0(calib, cam).inverse();
      View v;
      v.R = world_from_cam.topLeftCorner<3, 3>();
      v.o = world_from_cam.topRightCorner<3, 1>();
      const Matrix3d K = calib.cam.P_rect[cam].leftCols<3>();
      v.Kinv = K.inverse();
      v.f = K(0, 0);
      v.width = o.width;
      v.height = o.height;
      const Caster caster(scene, boxes, v, light);
      const Rendered r = render(caster, o.supersample);
      writer->write_frame(i, cam, r.image, depth_png(r.depth));
    }
    if (writer->has_scans()) writer->write_scan(i, scan(scene, boxes, poses[i] * cam0_from_velo));
    const size_t d = done.fetch_add(1) + 1;
    if (o.progress && ::isatty(2)) std::fprintf(stderr, "\rsynth: %zu/%zu frames", d, poses.size());
  });
  if (o.progress && ::isatty(2)) std::fprintf(stderr, "\n");
  summary.seconds_per_frame = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() /
                              static_cast<double>(poses.size());
  return summary;
}

}  // namespace sfm::synth
