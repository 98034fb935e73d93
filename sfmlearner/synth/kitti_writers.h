// The synthetic world's files in the KITTI layouts, one writer per layout:
// the mirror of io/kitti.h's readers, so every tool reads the world as it
// reads KITTI. generate() renders; a writer decides where each file goes.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <vector>

#include "sfmlearner/io/kitti.h"
#include "sfmlearner/synth/synth.h"

namespace sfm::synth {

class KittiWriter {
 public:
  virtual ~KittiWriter() = default;
  // The folder holding the images (SynthSummary::drive_dir).
  const std::string& folder() const { return folder_; }
  // Everything but the frames: calibration, poses, timestamps and (raw) the
  // oxts records. world_from_cam0: camera 0's pose at every frame.
  virtual void write_drive(const kitti::DriveCalib& rig, const std::vector<Eigen::Matrix4d>& world_from_cam0) = 0;
  // Frame i of camera cam: the image (BGR) and its depth (16-bit, 1/256 m).
  virtual void write_frame(size_t i, int cam, const cv::Mat& image, const cv::Mat& depth16) = 0;
  // Whether the layout holds lidar scans (raw drives, SynthOptions::velodyne),
  // and frame i's scan: x, y, z, reflectance per point, as KITTI's .bin.
  virtual bool has_scans() const { return false; }
  virtual void write_scan(size_t /*i*/, const std::vector<float>& /*points*/) {}

 protected:
  std::string folder_;
};

// The writer of o.layout, writing under o.out_dir.
std::unique_ptr<KittiWriter> make_kitti_writer(const SynthOptions& o);

}  // namespace sfm::synth
