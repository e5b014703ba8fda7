// The aprilgrid detector's first stage: the board's tags, found by the
// AprilTag library and looked for again where the board says some were
// missed (private to calib; aprilgrid.cc tells the whole story).
#pragma once

#include <map>
#include <opencv2/core.hpp>
#include <set>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/detect.h"
#include "tag_layout.h"

namespace iris::calib {

struct BoardTags {
  TagsById on_board;         // kept: ids of the board, each once
  std::vector<int> ignored;  // ids beyond the grid that the library read, sorted
  std::set<int> misfits;     // found, but only with quads that stray from the tag's border
  // Whether the board has Kalibr's black squares at the gap crossings.
  bool crossing_squares = false;
  // With crossing squares: each kept tag's corners refined as X-junctions
  // (all nullopt without DetectOptions::saddle_refinement).
  std::map<int, CornerFits> junctions;
};

// The tags of `grid` in `grey`. NotFound when a board tag id is seen twice
// (a second board, or a copy of a tag); the library's errors as they come.
absl::StatusOr<BoardTags> FindBoardTags(const geometry::AprilGridSpec& grid, const cv::Mat& grey,
                                        const DetectOptions& options);

}  // namespace iris::calib
