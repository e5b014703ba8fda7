// What the synthetic camera sees: a lens, a target, lighting and noise, and
// how the target moves. Built from a `sim:` URI or a YAML scene file.
//
//   sim:checkerboard?width=1280&height=960&fx=900&fy=900&cx=639.5&cy=479.5
//       &model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=1
//   sim:aprilgrid?target=board/target.yaml&blur=0.7&noise=2
//   sim:charuco?full_board=0        (or any built-in with target=charuco.yaml)
//   sim:scenes/lab.yaml             (any path that is not a built-in name)
//   sim:scenes/lab.yaml?seed=7      (query keys override the file's)
//
// Built-in targets: `checkerboard` is 9x6 inner corners at 0.03 m; `aprilgrid`
// is 6x6 tag36h11 tags of 0.04 m, tagSpacing 0.3, 2-bit border (as Kalibr
// prints them); `charuco` is OpenCV's tutorial board: 5x7 squares of 0.04 m,
// DICT_6X6_250 markers of 0.02 m (4x6 inner corners). A ChArUco board's
// markers carry the bits of OpenCV's own dictionary, drawn as
// cv::aruco::drawMarker draws them.
//
// Query keys, all optional (default in brackets):
//   width, height [1280, 960]       image size, pixels
//   fx, fy [900]; cx, cy [(w-1)/2, (h-1)/2]   pinhole intrinsics, pixels
//   model [radtan5]                 a lens model of geometry/camera_models.h, by
//                                   name (geometry::ParseModelName; a bad one is
//                                   an error that lists them all)
//   dist                            distortion terms, as many as the model has
//                                   [the model's kDefaultDistortion]
//   target                          a Kalibr target.yaml (relative to the working
//                                   directory; in a scene file, to that file):
//                                   checkerboard, aprilgrid or charuco
//   format [mono8]                  PixelFormat name of the delivered frames
//   fps [30]                        initial frame rate, 0.1..240
//   blur [0.5]                      Gaussian optical blur sigma, pixels
//   noise [1]                       read noise sigma, grey levels
//   shot_noise [1]                  0 | 1: photon noise from `full_well`
//   full_well [4000]                electrons collected by white paper at 10 ms, 0 dB
//   vignetting [0.15]               fraction of light lost in the image corners, 0..<1
//   exposure_us [10000], gain_db [0]  initial control values
//   white [230], black [25]         grey levels of paper and ink at 10 ms, 0 dB
//                                   (white=140&black=115: a print of 25 grey levels)
//   invert [0]                      0 | 1: paper and ink swapped on the pattern, the
//                                   other colouring (a checkerboard with a white
//                                   corner square). WARNING: on a checkerboard with
//                                   cols + rows odd that is the usual board turned by
//                                   half, and a detector gives it the ids of that
//                                   board: corner k where the truth has n - 1 - k.
//   gradient [0]                    fraction of the light lost across the board,
//                                   0..<1: it falls linearly from one side of the
//                                   board's outline in the image to the other, in a
//                                   direction drawn per view
//   glare [0]                       a specular patch on a glossy board: its peak adds
//                                   this many times white paper's light (0..10; 1 is
//                                   as bright again as white, which clips there). A
//                                   Gaussian of radius 0.3..0.6 square (or tag pitch) at
//                                   a point of the pattern, both drawn per view
//   jpeg_quality [0]                1..100: each frame JPEG-compressed at this quality
//                                   and decoded again (the artefacts are in the
//                                   delivered pixels); 0: off. 8-bit formats only
//   background [0.45]               albedo around the target, 0..1
//   seed [1]                        random views and noise (unsigned 64-bit)
//   motion [smooth]                 how the board goes from one random view to the
//                                   next: `smooth` as a hand moves it (held still
//                                   `pause` s, then gliding for `move` s, eased in
//                                   and out, with motion blur over the exposure),
//                                   or `jump`: a new view every `hold` frames.
//                                   Time is frame n at n / fps (the scene's fps).
//   pause [1], move [1]             seconds; smooth motion only (pause > 0)
//   hold [1]                        frames each random view is held still; giving
//                                   it without `motion` means motion=jump. With
//                                   noise=0 and shot_noise=0 a held frame with
//                                   unchanged exposure and gain is the previous
//                                   one again: the camera reuses its pixels
//                                   instead of rendering them (bench/ has the
//                                   render times), so it can feed 240 fps.
//   supersample [4]                 samples per pixel edge where an edge crosses a pixel
//   max_tilt [40], max_roll [20]    degrees; see ViewRange
//   full_board [1]                  0 | 1: every corner of the target in view (0:
//                                   views may show part of the board only)
//   corner_squares [1]              0 | 1: an aprilgrid's black squares at the gap
//                                   crossings, as Kalibr prints them. WARNING: they
//                                   cut the white quiet zone around each tag, and the
//                                   AprilTag 3 library then misses most tags (only
//                                   Kalibr's own detector copes); 0 leaves the
//                                   crossings white so that it finds them all.
//   min_distance, max_distance [0]  metres; 0 chooses from the focal length. For
//                                   small boards: a board face-on spans fraction f
//                                   of the image width at fx * pattern width /
//                                   (f * width) (its pattern: a checkerboard's
//                                   squares, an aprilgrid out to its crossing squares)
//   disconnect_after [0]            simulated unplug: after this many frames Grab
//                                   returns Unavailable ("camera disconnected") for
//                                   the rest of that opened instance; a fresh Open
//                                   starts over. 0: never.
//
// A rig: N cameras fixed to one another and triggered together, each a camera
// of its own (its own URI, serial and lens), all seeing the same board at the
// same instant: frame n of every camera of a rig has the same sequence and
// device time and shows the board in the same pose in the rig frame.
//
//   sim:rig?cameras=2&baseline=0.12&camera=1        (the checkerboard)
//   sim:aprilgrid?cameras=3&camera=2&cam2.model=kb4&cam2.dist=0.1,0,0,0
//   sim:scenes/lab_rig.yaml?camera=1                (a file with `rig:`)
//
// Camera 0's frame is the rig frame. Random views (and scripted poses) are
// rig_from_board, drawn for camera 0's lens as for a single camera, so camera
// 0 of a rig sees exactly what the same scene without the rig keys shows;
// camera i sees cam_i_from_rig * rig_from_board, and may see part of the
// board or none of it (full_board holds for camera 0 only). Every other key
// applies to the whole rig; each camera draws its own noise.
//   cameras [2]                     2..8 cameras; makes any scene a rig (`sim:rig`
//                                   is a checkerboard rig without it)
//   camera [0]                      0..cameras-1: which camera of the rig this is
//   baseline [0.12]                 metres: camera i sits at x = i * baseline in
//                                   the rig frame, looking along its z, so
//                                   cam_i_from_rig is the translation
//                                   (-i * baseline, 0, 0)
//   toe_in_deg [0]                  -45..45 degrees: each camera i > 0 is turned
//                                   about its y axis so that its optical axis
//                                   swings this much towards camera 0's side
//                                   (-x); with 2 cameras the axes then cross at
//                                   z = baseline / tan(toe_in_deg)
//   cam<i>.<lens key>               camera i's lens: model, width, height, fx, fy,
//                                   cx, cy or dist, as above (cam1.model=kb4&
//                                   cam1.width=640); the lens keys without a
//                                   prefix are every camera's defaults, except
//                                   that a camera with its own model does not
//                                   take another model's dist, nor one with its
//                                   own width (height) the shared cx (cy).
//                                   cam0.* changes the lens the views are drawn for
// Rig keys on a scene that is not a rig, a camera index outside the rig, and
// an unknown cam<i>.<key> are InvalidArgument naming the key and the value.
//
// Every key has a default; unknown keys are an error (typos must not pass),
// and a bad value is InvalidArgument naming the key, the value and what is
// expected. A missing scene file is NotFound.
//
// A scene file is a YAML mapping with the same keys (numbers as YAML scalars,
// `dist` a list or a comma string), plus:
//   target: {target_type: aprilgrid, tagCols: 6, ...}   # inline Kalibr form, or
//   target: board.yaml                                   # a path relative to the file
//   poses:                                                # scripted cam_from_board
//     - {angle_axis: [0, 0, 0], translation: [-0.12, -0.075, 0.5]}
//   rig:                                                  # 2..8 cameras, a rig
//     - {}                                                # camera 0: the rig frame
//     - {model: kb4, width: 640, height: 480, fx: 300, fy: 300,
//        dist: [0.1, 0, 0, 0],
//        cam_from_rig: {angle_axis: [0, 0.1, 0], translation: [-0.12, 0, 0]}}
// Each `rig:` entry takes the lens keys (as cam<i>.<key>, so query keys such as
// cam1.fx override them) and, for every camera but camera 0, its pose
// `cam_from_rig` (angle_axis in radians, translation in metres). Camera 0's
// frame is the rig frame: its cam_from_rig is left out or the identity
// (anything else is an error). With `rig:` the keys cameras, baseline and
// toe_in_deg are errors; `poses:` are then rig_from_board.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"

namespace iris::sim {

// How random views are drawn. The board's front always faces the camera,
// and is seen at most 15 degrees more obliquely than `max_tilt_deg`.
struct ViewRange {
  double min_distance_m = 0;  // 0: chosen from the focal length so the board fills the view
  double max_distance_m = 0;
  double max_tilt_deg = 40;  // board normal vs optical axis
  double max_roll_deg = 20;  // rotation about the optical axis
  bool full_board = true;    // every corner inside the image (with a margin)
};

struct SimScene {
  std::string name = "sim";
  geometry::Camera camera;  // the true lens
  geometry::TargetSpec target;
  drivers::PixelFormat format = drivers::PixelFormat::kMono8;

  double fps = 30;
  // Image formation, in grey levels of the 8-bit output where it applies.
  double blur_sigma_px = 0.5;  // Gaussian optical blur
  double read_noise = 1.0;     // standard deviation, grey levels
  bool shot_noise = true;      // photon noise, ~ sqrt(signal)
  double full_well = 4000;     // electrons at white, for the shot noise
  double vignetting = 0.15;    // fraction of light lost at the image corners
  double exposure_us = 10000;  // initial control values
  double gain_db = 0;
  double white = 230;          // grey level of white paper at exposure 10 ms, gain 0
  double black = 25;           // grey level of black ink likewise
  double background = 0.45;    // albedo around the target, 0..1
  int supersample = 4;         // samples per pixel edge, on edges
  bool corner_squares = true;  // aprilgrid: black squares at the gap crossings (Kalibr)
  // What prints and rooms add (sim/print_effects.h); the defaults add nothing.
  bool invert = false;   // paper and ink swapped on the pattern
  double gradient = 0;   // fraction of the light lost across the board, 0..<1
  double glare = 0;      // peak of the specular patch, in white paper's light
  int jpeg_quality = 0;  // 1..100: frames JPEG-compressed and decoded; 0 off

  uint64_t seed = 1;
  // How the board moves between random views (scene key `motion`).
  enum class Motion { kSmooth, kJump };
  Motion motion = Motion::kSmooth;
  double pause_s = 1;   // smooth: seconds each view is held still
  double move_s = 1;    // smooth: seconds to glide to the next view
  int hold_frames = 1;  // jump: frames each random view is held still
  ViewRange views;
  // Scripted trajectory; when non-empty it replaces the random views and
  // frame n shows poses[n % size] (the motion keys do not apply). In a rig
  // these are rig_from_board.
  std::vector<geometry::Rigid3> scripted_cam_from_board;

  // Simulated unplug: Grab fails with Unavailable after this many frames of
  // one opened camera. 0: never.
  int disconnect_after_frames = 0;

  // Set when this camera is one of a rig (RigFromUri). The random views and
  // the scripted poses are then rig_from_board, drawn for `views_camera`, and
  // this camera sees cam_from_rig * rig_from_board (CamFromBoardForFrame).
  // Unset, the camera is on its own: the views are cam_from_board, drawn for
  // `camera`.
  struct RigMember {
    int index = 0;                  // 0..N-1; camera 0's frame is the rig frame
    geometry::Rigid3 cam_from_rig;  // identity for camera 0
    geometry::Camera views_camera;  // camera 0's lens
  };
  std::optional<RigMember> rig;
};

// The cameras of a rig, as opened by `sim:` URIs with camera=0..N-1: the
// ground truth of every camera at once, without opening any.
//   auto rig = RigFromUri(*drivers::ParseCameraUri("sim:rig?baseline=0.2"));
//   for (const SimScene& scene : rig->cameras)
//     ... TruthForFrame(scene, n), Renderer::Create(scene) ...
struct SimRig {
  std::vector<SimScene> cameras;               // cameras[i].rig->index == i
  std::vector<geometry::Rigid3> cam_from_rig;  // cameras[i].rig->cam_from_rig; [0] identity
};

// The scene of a `sim:` URI; for a rig, that of its camera `camera`.
absl::StatusOr<SimScene> SceneFromUri(const drivers::CameraUri& uri);
// Every camera of the rig a `sim:` URI names (its `camera` key is checked,
// then ignored). A scene that is not a rig is a rig of one camera whose
// SimScene has no `rig`.
absl::StatusOr<SimRig> RigFromUri(const drivers::CameraUri& uri);
// The YAML form: the same keys as the URI query, plus `poses:` (a list of
// {angle_axis: [..], translation: [..]}, cam_from_board), `target:` inline
// or as a path, and `rig:`. For a rig, the camera its `camera` key names.
absl::StatusOr<SimScene> LoadSceneYaml(const std::string& path);

}  // namespace iris::sim
