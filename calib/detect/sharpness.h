// How blurred a target's edges are (private to calib).
//
// The measure is the edge spread: across a straight black/white edge the
// grey level rises from 10% to 90% of the step over a width w; for a
// Gaussian blur of sigma s, w = 2.563 s. EdgeBlurSigma reports w / 2.563,
// so an image blurred by a Gaussian of sigma s reads about
// sqrt(s^2 + 0.2) px: the pixel's own footprint and the interpolation add
// ~0.45 px in quadrature (0.85 px at sigma 0.7).
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <span>
#include <string_view>

#include "absl/status/status.h"

namespace iris::calib {

// The edge spread (as a Gaussian sigma, px) across the straight edge from
// `a` to `b`, measured at its middle from `reach_px` on either side (keep
// that inside the two flat regions the edge separates), averaged along the
// middle 40% of the edge over samples `along_step_px` apart. An edge too
// wide to rise from 10% to 90% between the profile's outer quarters reads as
// that bound, 1.5 reach / 2.563. nullopt when the profile leaves the image or
// its step is below `min_step` grey levels.
std::optional<double> EdgeBlurSigma(const cv::Mat& grey, const cv::Point2d& a, const cv::Point2d& b,
                                    double reach_px, double min_step = 20,
                                    double along_step_px = 1);

// NotFound when a board's median edge spread `edge_blur_px` is beyond
// `max_edge_blur_px` (DetectOptions::max_edge_blur_px; 0 accepts any), the
// message beginning "<board> found but too blurred to trust".
absl::Status CheckEdgeBlur(std::string_view board, double edge_blur_px, double max_edge_blur_px);

// Median of the measured values; NaN when there are none.
double Median(std::span<const double> values);

}  // namespace iris::calib
