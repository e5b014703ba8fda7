// The AprilTag library behind DetectAprilTags (private to calib).
#pragma once

#include <apriltag/apriltag.h>

#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/detect.h"

namespace iris::calib {

// tag36h11 with a black border of `border_bits`: the stock family's codes,
// with the data bits moved in by border_bits - 1 and the black square
// (width_at_border) and the whole tag (total_width) widened by twice that.
// The library then samples the data bits where such a tag prints them. Owns
// its bit tables and the stock family it copies the codes from.
//
// WARNING: a family serves one library detector at a time (the detector
// keeps its decoding tables in `impl` and frees them when it is destroyed),
// and must outlive it.
class Tag36h11Family {
 public:
  // InvalidArgument unless 1 <= border_bits <= 4.
  static absl::StatusOr<std::unique_ptr<Tag36h11Family>> Create(int border_bits);
  ~Tag36h11Family();
  Tag36h11Family(const Tag36h11Family&) = delete;
  Tag36h11Family& operator=(const Tag36h11Family&) = delete;

  apriltag_family_t* get() { return &family_; }
  int border_bits() const { return border_bits_; }

 private:
  Tag36h11Family(apriltag_family_t* stock, int border_bits);

  apriltag_family_t* stock_;  // owned: tag36h11_destroy
  int border_bits_;
  std::vector<uint32_t> bit_x_, bit_y_;
  apriltag_family_t family_;  // borrows stock_'s codes and name
};

// DetectAprilTags on a Mat (CV_8UC1), for the aprilgrid path.
absl::StatusOr<std::vector<AprilTagDetection>> DetectAprilTagsInMat(const cv::Mat& grey,
                                                                    const AprilTagOptions& options);

}  // namespace iris::calib
