#include "saddle_refine.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace iris::calib {
namespace {

// Least-squares quadratic a x^2 + b xy + c y^2 + d x + e y + f over the patch
// (coordinates relative to its centre), Gaussian-weighted; returns the
// saddle's offset, or false when the surface has no saddle there.
bool FitSaddle(const cv::Mat& patch, double half, cv::Point2d* offset) {
  const double weight_sigma = half / 1.5;
  cv::Matx66d normal = cv::Matx66d::zeros();
  cv::Vec6d rhs(0, 0, 0, 0, 0, 0);
  const int n = patch.rows;
  for (int row = 0; row < n; ++row) {
    const float* p = patch.ptr<float>(row);
    const double y = row - half;
    for (int col = 0; col < n; ++col) {
      const double x = col - half;
      const double w = std::exp(-(x * x + y * y) / (2 * weight_sigma * weight_sigma));
      const cv::Vec6d basis(x * x, x * y, y * y, x, y, 1.0);
      for (int i = 0; i < 6; ++i) {
        rhs[i] += w * basis[i] * p[col];
        for (int j = i; j < 6; ++j) normal(i, j) += w * basis[i] * basis[j];
      }
    }
  }
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < i; ++j) normal(i, j) = normal(j, i);
  cv::Vec6d coeffs;
  if (!cv::solve(normal, rhs, coeffs, cv::DECOMP_CHOLESKY)) return false;
  const double a = coeffs[0], b = coeffs[1], c = coeffs[2], d = coeffs[3], e = coeffs[4];
  // Saddle: the Hessian [2a b; b 2c] must be indefinite.
  const double det = 4 * a * c - b * b;
  if (!(det < 0)) return false;
  offset->x = (-2 * c * d + b * e) / det;
  offset->y = (b * d - 2 * a * e) / det;
  return std::isfinite(offset->x) && std::isfinite(offset->y);
}

}  // namespace

std::vector<bool> RefineSaddlePoints(const cv::Mat& grey, std::vector<cv::Point2f>* corners,
                                     const SaddleRefineOptions& options) {
  std::vector<bool> accepted(corners->size(), false);
  const int half = int(std::lround(options.half_window_px));
  // The patch carries a margin so that smoothing does not see its edge.
  const int margin = int(std::ceil(3 * options.presmooth_sigma));
  const int size = 2 * (half + margin) + 1;
  cv::Mat grey_float;
  grey.convertTo(grey_float, CV_32F);
  cv::Mat patch, smooth;
  for (size_t k = 0; k < corners->size(); ++k) {
    const cv::Point2d start = (*corners)[k];
    cv::Point2d estimate = start;
    bool ok = true;
    for (int iter = 0; iter < options.iterations && ok; ++iter) {
      if (estimate.x < size || estimate.y < size || estimate.x > grey.cols - size ||
          estimate.y > grey.rows - size) {
        ok = false;
        break;
      }
      cv::getRectSubPix(grey_float, cv::Size(size, size), cv::Point2f(estimate), patch, CV_32F);
      if (options.presmooth_sigma > 0) {
        cv::GaussianBlur(patch, smooth, cv::Size(), options.presmooth_sigma);
      } else {
        smooth = patch;
      }
      const cv::Mat core = smooth(cv::Rect(margin, margin, 2 * half + 1, 2 * half + 1));
      cv::Point2d offset;
      if (!FitSaddle(core, half, &offset)) {
        ok = false;
        break;
      }
      estimate += offset;
      if (std::hypot(offset.x, offset.y) < 1e-3) break;
    }
    if (ok && std::hypot(estimate.x - start.x, estimate.y - start.y) <= options.max_shift_px) {
      (*corners)[k] = cv::Point2f(estimate);
      accepted[k] = true;
    }
  }
  return accepted;
}

}  // namespace iris::calib
