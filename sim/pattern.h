// The printed target as a grid of axis-aligned cells of constant albedo.
//
// Along each board axis the pattern is cut at every edge it has (square
// edges, tag bit edges, gaps, the white margin); a cell is one segment of x
// times one segment of y. Every cell is convex (a rectangle, or a strip or
// quadrant of the background), so a pixel whose four corners land in one
// cell sees a single albedo.
//
// Checkerboard: (cols+1) x (rows+1) squares; square (i, j) spans
// [i, i+1] x [j, j+1] spacings, i, j from -1, and is black when i + j is even,
// so the outer square diagonal to corner 0 (and the one after it) is black.
// Then a white margin of one square, then the background.
// AprilGrid: Kalibr's layout: tag36h11 tags with a black border of
// `border_bits`, white gaps of tag_spacing * tag_size, black squares of the
// gap's size at every gap crossing (also the outer ones; white instead when
// `corner_squares` is false), a white margin of half a tag, then the
// background.
// ChArUco: squares_x x squares_y squares from the board origin, black where
// CharucoSpec::HasMarker is false; each white square holds its marker, a
// one-bit black border around the dictionary's bits, centred; then a white
// margin of half a square, then the background.
#pragma once

#include <algorithm>
#include <string_view>
#include <vector>

#include "iris/geometry/target.h"

namespace iris::sim::internal {

// Cuts of one board axis, with O(1) lookup of the segment holding a value.
class Axis {
 public:
  explicit Axis(std::vector<double> cuts);  // strictly increasing

  // 0 below the first cut, NumSegments() - 1 from the last; else k with
  // cuts[k-1] <= v < cuts[k]. NaN gives 0.
  int Segment(double v) const {
    if (!(v >= cuts_.front())) return 0;
    if (v >= cuts_.back()) return int(cuts_.size());
    const int bucket = std::min(int((v - cuts_.front()) * inv_bucket_), int(first_.size()) - 1);
    int k = first_[bucket];
    while (v >= cuts_[k]) ++k;
    return k;
  }
  int NumSegments() const { return int(cuts_.size()) + 1; }

 private:
  std::vector<double> cuts_;
  double inv_bucket_ = 0;
  std::vector<int> first_;  // segment at the start of each bucket
};

class Pattern {
 public:
  // Albedo of white paper is 1, of black ink `black_albedo`. `invert` swaps
  // paper and ink inside the margin (the other colouring of the same layout).
  Pattern(const geometry::TargetSpec& target, float black_albedo, float background_albedo,
          bool corner_squares = true, bool invert = false);

  int Cell(double x_in_board, double y_in_board) const {
    return CellOf(SegmentX(x_in_board), SegmentY(y_in_board));
  }
  // Cells are indexed by their segment along x and along y.
  int SegmentX(double x_in_board) const { return x_.Segment(x_in_board); }
  int SegmentY(double y_in_board) const { return y_.Segment(y_in_board); }
  int CellOf(int segment_x, int segment_y) const {
    return segment_y * x_.NumSegments() + segment_x;
  }
  // Albedo per cell of the printed side, or of the plain back of the board.
  const std::vector<float>& Albedos(bool front) const { return front ? albedo_ : back_albedo_; }
  float background() const { return background_; }

 private:
  Axis x_;
  Axis y_;
  float background_;
  std::vector<float> albedo_;       // indexed by cell
  std::vector<float> back_albedo_;  // likewise
};

// Bitmaps of tag36h11 tags 0..count-1 with a black border of `border_bits`:
// each (6 + 2 border_bits)^2 values, row-major, row 0 at the top of the
// printed tag; true is white. Data bits sit where the AprilTag library
// samples them (its bit_x/bit_y, shifted inward by border_bits - 1).
std::vector<std::vector<bool>> TagBitmaps(int count, int border_bits);

// Bitmaps of markers 0..count-1 of an OpenCV predefined ArUco dictionary
// (geometry::ArucoDictionary::name), as OpenCV draws them: each
// (bits + 2)^2 values with a one-bit black border, row-major, row 0 at the
// top of the printed marker; true is white. `count` must not exceed the
// dictionary's size, and the name must be known (CheckCharucoSpec).
std::vector<std::vector<bool>> ArucoBitmaps(std::string_view dictionary, int count);

}  // namespace iris::sim::internal
