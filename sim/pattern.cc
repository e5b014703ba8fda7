#include "pattern.h"

#include <apriltag/tag36h11.h>

#include <cassert>
#include <cmath>
#include <memory>
#include <variant>

namespace iris::sim::internal {
namespace {

struct Label {
  enum Kind { kBackground, kMargin, kGap, kCell } kind = kBackground;
  int index = 0;  // square (checkerboard, from -1) or tag column/row (aprilgrid)
  int bit = 0;    // bit column (x) or bit row from the bottom (y) inside a tag;
                  // charuco: bit column or row from the top inside the marker, -1
                  // between the marker and its square's edge
};

struct AxisLayout {
  std::vector<double> cuts;
  std::vector<Label> labels;  // one per segment: cuts.size() + 1
};

// Squares -1..n-1 of `spacing`, a margin square each side.
AxisLayout CheckerboardAxis(int inner_corners, double spacing) {
  AxisLayout layout;
  for (int k = -2; k <= inner_corners + 1; ++k) layout.cuts.push_back(k * spacing);
  layout.labels.push_back({Label::kBackground});
  layout.labels.push_back({Label::kMargin});
  for (int i = -1; i <= inner_corners - 1; ++i) layout.labels.push_back({Label::kCell, i});
  layout.labels.push_back({Label::kMargin});
  layout.labels.push_back({Label::kBackground});
  return layout;
}

// Gap, tag, gap, ..., tag, gap, with `bits` cells per tag and a margin each side.
AxisLayout AprilGridAxis(int tags, double tag_size, double gap, int bits, double margin) {
  AxisLayout layout;
  const double pitch = tag_size + gap;
  layout.cuts.push_back(-gap - margin);
  layout.cuts.push_back(-gap);
  layout.labels.push_back({Label::kBackground});
  layout.labels.push_back({Label::kMargin});
  layout.labels.push_back({Label::kGap});
  for (int t = 0; t < tags; ++t) {
    for (int k = 0; k <= bits; ++k) layout.cuts.push_back(t * pitch + tag_size * k / bits);
    for (int k = 0; k < bits; ++k) layout.labels.push_back({Label::kCell, t, k});
    layout.labels.push_back({Label::kGap});
  }
  const double end = (tags - 1) * pitch + tag_size + gap;
  layout.cuts.push_back(end);
  layout.cuts.push_back(end + margin);
  layout.labels.push_back({Label::kMargin});
  layout.labels.push_back({Label::kBackground});
  return layout;
}

// Squares 0..squares-1, each with the cuts of a centred marker of `cells`
// bits (border included), a margin each side.
AxisLayout CharucoAxis(int squares, double square, double marker, int cells, double margin) {
  AxisLayout layout;
  const double inset = (square - marker) / 2;
  layout.cuts = {-margin, 0.0};
  layout.labels = {{Label::kBackground}, {Label::kMargin}};
  for (int i = 0; i < squares; ++i) {
    for (int k = 0; k <= cells; ++k) layout.cuts.push_back(i * square + inset + marker * k / cells);
    layout.cuts.push_back((i + 1) * square);
    layout.labels.push_back({Label::kCell, i, -1});
    for (int k = 0; k < cells; ++k) layout.labels.push_back({Label::kCell, i, k});
    layout.labels.push_back({Label::kCell, i, -1});
  }
  layout.cuts.push_back(squares * square + margin);
  layout.labels.push_back({Label::kMargin});
  layout.labels.push_back({Label::kBackground});
  return layout;
}

using FamilyPtr = std::unique_ptr<apriltag_family_t, decltype(&tag36h11_destroy)>;

}  // namespace

Axis::Axis(std::vector<double> cuts) : cuts_(std::move(cuts)) {
  assert(cuts_.size() >= 2);
  double narrowest = cuts_.back() - cuts_.front();
  for (size_t k = 1; k < cuts_.size(); ++k) {
    assert(cuts_[k] > cuts_[k - 1]);
    narrowest = std::min(narrowest, cuts_[k] - cuts_[k - 1]);
  }
  // Buckets narrower than any segment hold at most one cut: one comparison.
  const double span = cuts_.back() - cuts_.front();
  const int buckets = int(std::clamp(std::ceil(2 * span / narrowest), 1.0, double(1 << 16)));
  inv_bucket_ = buckets / span;
  first_.resize(buckets);
  int k = 1;
  for (int b = 0; b < buckets; ++b) {
    const double start = cuts_.front() + b / inv_bucket_;
    while (k < int(cuts_.size()) - 1 && cuts_[k] <= start) ++k;
    first_[b] = k;
  }
}

std::vector<std::vector<bool>> TagBitmaps(int count, int border_bits) {
  FamilyPtr family(tag36h11_create(), &tag36h11_destroy);
  const int data_bits = int(std::lround(std::sqrt(double(family->nbits))));  // 6
  const int stock_border = (family->width_at_border - data_bits) / 2;        // 1
  const int shift = border_bits - stock_border;
  const int width = data_bits + 2 * border_bits;
  assert(count <= int(family->ncodes));
  std::vector<std::vector<bool>> bitmaps;
  for (int id = 0; id < count; ++id) {
    std::vector<bool> bitmap(size_t(width * width), false);
    const uint64_t code = family->codes[id];
    // The library reads bit i (most significant first) at (bit_x[i], bit_y[i]); 1 is white.
    for (uint32_t i = 0; i < family->nbits; ++i) {
      const bool white = (code >> (family->nbits - 1 - i)) & 1;
      const int x = int(family->bit_x[i]) + shift;
      const int y = int(family->bit_y[i]) + shift;
      bitmap[size_t(y * width + x)] = white;
    }
    bitmaps.push_back(std::move(bitmap));
  }
  return bitmaps;
}

Pattern::Pattern(const geometry::TargetSpec& target, float black_albedo, float background_albedo,
                 bool corner_squares, bool invert)
    : x_({0.0, 1.0}), y_({0.0, 1.0}), background_(background_albedo) {
  constexpr float kWhite = 1.0f;
  constexpr float kBoardBack = 0.6f;
  AxisLayout x_layout, y_layout;
  std::vector<std::vector<bool>> bitmaps;
  int tag_cols = 0;
  int tag_bits = 0;
  const geometry::CharucoSpec* charuco = std::get_if<geometry::CharucoSpec>(&target.board);
  if (const auto* cb = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    x_layout = CheckerboardAxis(cb->cols, cb->col_spacing_m);
    y_layout = CheckerboardAxis(cb->rows, cb->row_spacing_m);
  } else if (charuco != nullptr) {
    const geometry::ArucoDictionary* dictionary =
        geometry::FindArucoDictionary(charuco->dictionary);
    assert(dictionary != nullptr);
    tag_bits = dictionary->marker_bits + 2;
    const double square = charuco->square_size_m, marker = charuco->marker_size_m;
    x_layout = CharucoAxis(charuco->squares_x, square, marker, tag_bits, square / 2);
    y_layout = CharucoAxis(charuco->squares_y, square, marker, tag_bits, square / 2);
    bitmaps = ArucoBitmaps(charuco->dictionary, charuco->NumMarkers());
  } else {
    const auto& grid = std::get<geometry::AprilGridSpec>(target.board);
    const double gap = grid.tag_size_m * grid.tag_spacing;
    tag_bits = 6 + 2 * grid.border_bits;
    tag_cols = grid.tag_cols;
    x_layout = AprilGridAxis(grid.tag_cols, grid.tag_size_m, gap, tag_bits, grid.tag_size_m / 2);
    y_layout = AprilGridAxis(grid.tag_rows, grid.tag_size_m, gap, tag_bits, grid.tag_size_m / 2);
    bitmaps = TagBitmaps(grid.tag_cols * grid.tag_rows, grid.border_bits);
  }
  x_ = Axis(x_layout.cuts);
  y_ = Axis(y_layout.cuts);
  const bool checkerboard = target.IsCheckerboard();
  for (const Label& ly : y_layout.labels) {
    for (const Label& lx : x_layout.labels) {
      float albedo;
      if (lx.kind == Label::kBackground || ly.kind == Label::kBackground) {
        albedo = background_albedo;
      } else if (lx.kind == Label::kMargin || ly.kind == Label::kMargin) {
        albedo = kWhite;
      } else {
        bool ink;
        if (checkerboard) {
          ink = ((lx.index + ly.index) & 1) == 0;
        } else if (charuco != nullptr) {
          const int marker = charuco->MarkerIdAt(lx.index, ly.index);
          if (marker < 0) {
            ink = true;  // a black square
          } else if (lx.bit < 0 || ly.bit < 0) {
            ink = false;  // the white square around a marker
          } else {
            // Board y is down, as the bitmap's rows.
            ink = !bitmaps[size_t(marker)][size_t(ly.bit * tag_bits + lx.bit)];
          }
        } else if (lx.kind == Label::kGap && ly.kind == Label::kGap) {
          ink = corner_squares;  // the squares at the gap crossings
        } else if (lx.kind == Label::kGap || ly.kind == Label::kGap) {
          ink = false;
        } else {
          // Board y is up, bitmap rows go down.
          const auto& bitmap = bitmaps[size_t(ly.index * tag_cols + lx.index)];
          ink = !bitmap[size_t((tag_bits - 1 - ly.bit) * tag_bits + lx.bit)];
        }
        albedo = ink != invert ? black_albedo : kWhite;
      }
      albedo_.push_back(albedo);
      const bool off_board = lx.kind == Label::kBackground || ly.kind == Label::kBackground;
      back_albedo_.push_back(off_board ? background_albedo : kBoardBack);
    }
  }
}

}  // namespace iris::sim::internal
