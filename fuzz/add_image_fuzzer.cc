// An uploaded image as CalibrationService.AddImage hands it to the session:
// bytes into CalibrationSession::AddEncodedImage, which decodes them (PNG or
// JPEG, within the pixel budget) and looks for the target.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "iris/session/calibration_session.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // A fresh session per input, so that each input's outcome is its own (the
  // first image fixes a session's size).
  iris::session::SessionOptions options;
  options.target.board = iris::geometry::CheckerboardSpec{
      .cols = 4, .rows = 3, .row_spacing_m = 0.02, .col_spacing_m = 0.02};
  options.auto_capture = false;
  auto session = iris::session::CalibrationSession::Create(options);
  if (!session.ok()) std::abort();
  // Errors are statuses (not an image, corrupt, too large) or rejected
  // events; anything else is a bug.
  (void)(*session)->AddEncodedImage(std::span<const uint8_t>(data, size), "fuzz.png");
  return 0;
}
