// Marker bits from OpenCV's own predefined dictionaries, so that rendered
// ChArUco boards are the ones OpenCV prints and detects.
#include <cassert>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/dictionary.hpp>

#include "iris/geometry/target.h"
#include "pattern.h"

namespace iris::sim::internal {

std::vector<std::vector<bool>> ArucoBitmaps(std::string_view dictionary, int count) {
  const geometry::ArucoDictionary* info = geometry::FindArucoDictionary(dictionary);
  assert(info != nullptr);
  const cv::Ptr<cv::aruco::Dictionary> markers =
      cv::aruco::getPredefinedDictionary(cv::aruco::PREDEFINED_DICTIONARY_NAME(info->opencv_id));
  assert(markers->markerSize == info->marker_bits && count <= markers->bytesList.rows);
  const int cells = info->marker_bits + 2;
  std::vector<std::vector<bool>> bitmaps;
  bitmaps.reserve(size_t(count));
  for (int id = 0; id < count; ++id) {
    // One pixel per bit, border included: exactly the printed cells.
    cv::Mat image;
    cv::aruco::drawMarker(markers, id, cells, image, 1);
    std::vector<bool> bitmap(size_t(cells * cells));
    for (int y = 0; y < cells; ++y) {
      for (int x = 0; x < cells; ++x) bitmap[size_t(y * cells + x)] = image.at<uint8_t>(y, x) > 127;
    }
    bitmaps.push_back(std::move(bitmap));
  }
  return bitmaps;
}

}  // namespace iris::sim::internal
