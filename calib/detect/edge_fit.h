// A tag's border edges as blurred steps: corners where two fitted edges
// meet, and a check that a quad follows the border (private to calib).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>

#include "tag_layout.h"

namespace iris::calib {

struct Line {
  Eigen::Vector2d point;
  Eigen::Vector2d direction;  // unit
};

// The straight edge that best explains the pixels of a band as a blurred
// step, dark inside to bright outside: the model
//   lo + (hi - lo) Phi((s - offset - tilt u) / sigma),
// s the distance along `outward` from the line through `origin` along
// `along` (unit vectors), u the position t along it scaled to [-1, 1] over
// [t0, t1], fitted by least squares from sigma = sigma_guess. A pixel's area
// adds to the Gaussian blur in quadrature, so the model holds on the pixels
// themselves, and no interpolation between them biases the edge (the
// mid-level crossings of interpolated profiles across the same bands gave
// 0.07 px RMS where this gives 0.04). The band is the pixels with
// t0 <= t <= t1 and |s| <= half_width in the image. nullopt when too little
// of either side of it is in the image, the step is under kMinEdgeStep or
// the edge leaves the band.
std::optional<Line> FitEdgeStep(const cv::Mat& grey, const Eigen::Vector2d& origin,
                                const Eigen::Vector2d& along, const Eigen::Vector2d& outward,
                                double t0, double t1, double half_width, double sigma_guess);

// A tag's corners where there is no crossing square to make X-junctions:
// each where the lines fitted to the halves of its two edges next to it
// meet (lens distortion bends a whole edge by tenths of a pixel, a half
// much less). `quad` is the library's, `blur_px` the image's edge blur
// (sigma). A corner is nullopt where one of its half edges does not fit
// (mostly at the image's edge) or it would move more than
// kMaxEdgeFitMovePx.
CornerFits CornersFromEdges(const cv::Mat& grey, const TagQuad& quad, int border_bits,
                            double blur_px);

// Of the samples beside the quad's edges, how many fall on the wrong side of
// the level midway between the inside and outside means. A corner on the
// wrong junction (a data bit's, a square's far corner: the library's quad
// was off by more than the refinement's reach) tilts its two edges off the
// tag's border. -1 when a sample leaves the image.
int EdgeSideErrors(const cv::Mat& grey, const TagQuad& quad, int border_bits);

// Grey levels between the black border and the white gap below which an
// edge is too faint to fit or to vote.
inline constexpr double kMinEdgeStep = 20;

}  // namespace iris::calib
