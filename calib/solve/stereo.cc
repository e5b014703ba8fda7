#include "iris/calib/stereo.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <vector>

#include "absl/status/status.h"

namespace iris::calib {
namespace {

cv::Mat DistortionCoefficients(const geometry::Camera& camera) {
  return cv::Mat(OpenCvDistortion(camera), true).reshape(1, 1);
}

std::array<int, 4> Region(const cv::Rect& rect) {
  return {rect.x, rect.y, rect.width, rect.height};
}

}  // namespace

std::vector<double> OpenCvDistortion(const geometry::Camera& camera) {
  const auto params = camera.Params();
  std::vector<double> terms(params.begin() + 4, params.end());
  if (terms.empty()) terms.assign(5, 0.0);
  return terms;
}

Eigen::Matrix3d RotationMatrix(const geometry::Rigid3& pose) {
  return Eigen::Matrix<double, 3, 3, Eigen::RowMajor>(pose.rotation.data());
}

Eigen::Matrix3d CameraMatrix(const geometry::Camera& camera) {
  Eigen::Matrix3d k;
  k << camera.params[0], 0, camera.params[2], 0, camera.params[1], camera.params[3], 0, 0, 1;
  return k;
}

EpipolarGeometry EpipolarFromPose(const geometry::Camera& first, const geometry::Camera& second,
                                  const geometry::Rigid3& second_from_first) {
  const Eigen::Vector3d t(second_from_first.translation.data());
  Eigen::Matrix3d t_cross;
  t_cross << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  EpipolarGeometry epipolar;
  epipolar.essential = t_cross * RotationMatrix(second_from_first);
  epipolar.fundamental = CameraMatrix(second).inverse().transpose() * epipolar.essential *
                         CameraMatrix(first).inverse();
  return epipolar;
}

absl::StatusOr<StereoRectification> RectifyStereo(const geometry::Camera& first,
                                                  const geometry::Camera& second,
                                                  const geometry::Rigid3& second_from_first,
                                                  double alpha) {
  if (!(alpha >= 0 && alpha <= 1)) {
    return absl::InvalidArgumentError(
        fmt::format("RectifyStereo: alpha must be in [0, 1], got {}", alpha));
  }
  const bool first_fisheye = first.model == geometry::ModelId::kKannalaBrandt4;
  const bool second_fisheye = second.model == geometry::ModelId::kKannalaBrandt4;
  if (first_fisheye != second_fisheye) {
    return absl::InvalidArgumentError(fmt::format(
        "RectifyStereo: cannot rectify a {} camera with a {} one: OpenCV rectifies two fisheye "
        "(kb4) cameras or two perspective ones",
        geometry::ModelName(first.model), geometry::ModelName(second.model)));
  }
  const Eigen::Vector3d t(second_from_first.translation.data());
  if (!(t.norm() > 1e-9)) {
    return absl::InvalidArgumentError(
        "RectifyStereo: the cameras' centres coincide: a pair without a baseline has no "
        "epipolar geometry to rectify");
  }
  cv::Mat k1, k2, rotation, translation;
  cv::eigen2cv(CameraMatrix(first), k1);
  cv::eigen2cv(CameraMatrix(second), k2);
  cv::eigen2cv(RotationMatrix(second_from_first), rotation);
  cv::eigen2cv(t, translation);
  const cv::Size size(first.width, first.height);
  cv::Mat r1, r2, p1, p2, q;
  StereoRectification out;
  // OpenCV throws on input it cannot use (a rig.json is anyone's file).
  try {
    if (first_fisheye) {
      cv::fisheye::stereoRectify(k1, DistortionCoefficients(first), k2,
                                 DistortionCoefficients(second), size, rotation, translation, r1,
                                 r2, p1, p2, q, cv::CALIB_ZERO_DISPARITY, size, alpha);
      // cv::fisheye gives no valid regions: the whole image.
      out.first_valid = out.second_valid = {0, 0, first.width, first.height};
    } else {
      cv::Rect first_valid, second_valid;
      cv::stereoRectify(k1, DistortionCoefficients(first), k2, DistortionCoefficients(second), size,
                        rotation, translation, r1, r2, p1, p2, q, cv::CALIB_ZERO_DISPARITY, alpha,
                        size, &first_valid, &second_valid);
      out.first_valid = Region(first_valid);
      out.second_valid = Region(second_valid);
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        fmt::format("RectifyStereo: OpenCV cannot rectify this pair: {}", e.what()));
  }
  if (!(r1.total() == 9 && p1.total() == 12 && q.total() == 16) || !cv::checkRange(r1) ||
      !cv::checkRange(r2) || !cv::checkRange(p1) || !cv::checkRange(p2)) {
    return absl::InvalidArgumentError(
        "RectifyStereo: the rectification of this pair is not finite: check the cameras' "
        "intrinsics and relative pose");
  }
  cv::cv2eigen(r1, out.first_rotation);
  cv::cv2eigen(r2, out.second_rotation);
  cv::cv2eigen(p1, out.first_projection);
  cv::cv2eigen(p2, out.second_projection);
  cv::cv2eigen(q, out.disparity_to_depth);
  // OpenCV puts the baseline term in P2(1, 3) for a vertical pair.
  out.vertical = std::abs(out.second_projection(1, 3)) > std::abs(out.second_projection(0, 3));
  return out;
}

}  // namespace iris::calib
