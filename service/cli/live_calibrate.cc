#include "live_calibrate.h"

#include <fmt/format.h>
#include <grpcpp/client_context.h>
#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "iris/calib/export.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"
#include "iris/v1/calibration.grpc.pb.h"

namespace iris::cli {
namespace {

constexpr auto kCallTimeout = std::chrono::seconds(30);

// Set by the signal handler; nothing else is async-signal-safe enough.
std::atomic<bool> interrupt_received{false};
extern "C" void OnInterrupt(int /*signal*/) { interrupt_received = true; }

// Ctrl-C (and SIGTERM) while a session is open: the handler only raises a
// flag; a thread of its own cancels the current call (which a handler may
// not do), and the session is closed before exiting.
class InterruptWatcher {
 public:
  InterruptWatcher() {
    struct sigaction action {};
    action.sa_handler = OnInterrupt;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &previous_int_);
    sigaction(SIGTERM, &action, &previous_term_);
    thread_ = std::thread([this] {
      while (!done_) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        if (!interrupt_received) continue;
        std::lock_guard lock(mutex_);
        if (context_ != nullptr) context_->TryCancel();
      }
    });
  }
  ~InterruptWatcher() {
    done_ = true;
    thread_.join();
    sigaction(SIGINT, &previous_int_, nullptr);
    sigaction(SIGTERM, &previous_term_, nullptr);
  }

  // The call to cancel on a signal (null: none).
  void Watch(grpc::ClientContext* context) {
    std::lock_guard lock(mutex_);
    context_ = context;
    if (interrupt_received && context_ != nullptr) context_->TryCancel();
  }
  bool interrupted() const { return interrupt_received; }

 private:
  struct sigaction previous_int_ {};
  struct sigaction previous_term_ {};
  std::atomic<bool> done_{false};
  std::mutex mutex_;
  grpc::ClientContext* context_ = nullptr;
  std::thread thread_;
};

struct CallContext : grpc::ClientContext {
  CallContext() { set_deadline(std::chrono::system_clock::now() + kCallTimeout); }
};

int Fail(int code, const std::string& message) {
  std::cerr << "iris calibrate: " << message << "\n";
  return code;
}

// Bad requests are the user's to fix (2); the rest failed while running (1).
int ExitCodeOf(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::NOT_FOUND:
    case grpc::StatusCode::FAILED_PRECONDITION:
    case grpc::StatusCode::UNAUTHENTICATED:
      return 2;
    default:
      return 1;
  }
}

// "duplicate 20, moving 188": in name order, so that the line stays put
// (a protobuf map has no order).
std::string Rejections(const v1::SessionProgress& progress) {
  const std::map<std::string, int32_t> sorted(progress.rejections().begin(),
                                              progress.rejections().end());
  std::string text;
  for (const auto& [code, count] : sorted) {
    text += fmt::format("{}{} {}", text.empty() ? "" : ", ", code, count);
  }
  return text;
}

std::string ProgressLine(const v1::SessionProgress& progress) {
  constexpr int kBarWidth = 20;
  const int target = std::max(progress.target_views(), 1);
  const int filled = std::min(kBarWidth, progress.views_accepted() * kBarWidth / target);
  std::string tilts = "-";
  if (progress.coverage().tilt_deg_size() > 0) {
    const auto [lo, hi] = std::minmax_element(progress.coverage().tilt_deg().begin(),
                                              progress.coverage().tilt_deg().end());
    tilts = fmt::format("{:.0f}-{:.0f} deg", *lo, *hi);
  }
  std::string line =
      fmt::format("views {:3d}/{} [{}{}]  coverage {:3.0f}%  tilt {}  rejected {}",
                  progress.views_accepted(), progress.target_views(),
                  std::string(size_t(filled), '#'), std::string(size_t(kBarWidth - filled), '.'),
                  100 * progress.coverage().image_fraction(), tilts, progress.views_rejected());
  if (progress.views_rejected() > 0) line += fmt::format(" ({})", Rejections(progress));
  return line;
}

std::string IsoNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

// The result as the calib export's record, to write the same files as the
// offline command.
absl::StatusOr<calib::CalibrationRecord> RecordOf(const v1::CalibrationResult& result) {
  const v1::Calibration& calibration = result.calibration();
  absl::StatusOr<geometry::ModelId> model = geometry::ParseModelName(calibration.model());
  if (!model.ok()) return model.status();
  if (result.parameters_size() != geometry::NumParams(*model)) {
    return absl::InternalError(fmt::format("irisd sent {} parameters for {}",
                                           result.parameters_size(), calibration.model()));
  }
  std::vector<double> distortion;
  calib::CalibrationRecord record;
  for (int i = 0; i < result.parameters_size(); ++i) {
    if (i >= 4) distortion.push_back(result.parameters(i).value());
    record.param_std.push_back(result.parameters(i).std());
  }
  absl::StatusOr<geometry::Camera> camera = geometry::Camera::Create(
      *model, calibration.width(), calibration.height(), result.parameters(0).value(),
      result.parameters(1).value(), result.parameters(2).value(), result.parameters(3).value(),
      distortion);
  if (!camera.ok()) return camera.status();
  record.camera = *camera;
  record.rms_px = calibration.rms_px();
  record.calibration_time = IsoNow();
  record.camera_name = calibration.serial().empty() ? "camera" : calibration.serial();
  for (const v1::ViewResult& view : result.views()) {
    calib::ViewRecord& out = record.views.emplace_back();
    out.name = view.name();
    out.rms_px = view.rms_px();
    out.corners = view.corners();
    out.outliers = view.outliers();
    out.rejected = view.corners() == 0;
  }
  for (const v1::Warning& warning : calibration.warnings()) {
    record.warnings.push_back({warning.code(), warning.message()});
  }
  return record;
}

void PrintSummary(const v1::Session& session, const v1::SessionProgress& progress,
                  const v1::CalibrationResult& result, double collect_s) {
  const v1::Calibration& calibration = result.calibration();
  std::string out = fmt::format("camera   {} (serial {}, {}x{})\n", session.camera_id(),
                                session.serial(), session.width(), session.height());
  out += fmt::format(
      "views    {} accepted, {} rejected{} in {:.1f} s\n", progress.views_accepted(),
      progress.views_rejected(),
      progress.views_rejected() > 0 ? fmt::format(" ({})", Rejections(progress)) : "", collect_s);
  out += fmt::format("model    {} ({})\n", calibration.model(), calibration.distortion_model());
  out += fmt::format("rms      {:.4f} px over {} corners, {} outlier(s); solved in {:.2f} s\n",
                     calibration.rms_px(), result.corners_used(), result.outliers(),
                     result.solve_seconds());
  for (int i = 0; i < result.parameters_size(); ++i) {
    const v1::ParameterEstimate& p = result.parameters(i);
    out += i < 4 ? fmt::format("{:<8} {:.3f} ± {:.4g} px\n", p.name(), p.value(), p.std())
                 : fmt::format("{:<8} {:.6f} ± {:.4g}\n", p.name(), p.value(), p.std());
  }
  double worst = 0;
  std::string worst_name;
  for (const v1::ViewResult& view : result.views()) {
    if (view.rms_px() > worst) worst = view.rms_px(), worst_name = view.name();
  }
  if (!worst_name.empty()) out += fmt::format("worst    {} at {:.3f} px\n", worst_name, worst);
  out += fmt::format(
      "coverage {:.0f}% of {}x{} cells hold corners; supported region {:.0f}% of the image\n",
      100 * result.coverage().image_fraction(), result.coverage().grid_cols(),
      result.coverage().grid_rows(), 100 * calibration.supported_fraction());
  out += fmt::format("fov      {:.1f} deg horizontal; board normals span {:.1f} deg\n",
                     result.hfov_deg(), result.tilt_spread_deg());
  if (calibration.warnings_size() == 0) {
    out += "warnings none\n";
  } else {
    out += fmt::format("warnings {}\n", calibration.warnings_size());
    for (const v1::Warning& warning : calibration.warnings()) {
      out += fmt::format("  {}: {}\n", warning.code(), warning.message());
    }
  }
  std::cout << out << std::flush;
}

class LiveSession {
 public:
  LiveSession(v1::CalibrationService::Stub* stub, InterruptWatcher* interrupts)
      : stub_(stub), interrupts_(interrupts) {}
  ~LiveSession() { Close(); }

  grpc::Status Create(const v1::CreateSessionRequest& request) {
    const grpc::Status status =
        Interruptible(&v1::CalibrationService::Stub::CreateSession, request, &session_);
    open_ = status.ok();
    return status;
  }

  // Follows the progress until enough views are in (true), or the stream
  // ends, the time is up or the user interrupts (false, with *status).
  bool Collect(double timeout_s, v1::SessionProgress* progress, grpc::Status* status) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::milliseconds(int64_t(timeout_s * 1000)));
    interrupts_->Watch(&context);
    v1::WatchSessionRequest request;
    request.set_session_id(session_.session_id());
    auto reader = stub_->WatchSession(&context, request);
    const bool tty = isatty(STDERR_FILENO) != 0;
    int shown_views = -1;
    std::string shown_hint;
    // A log (not a terminal) gets a line for every new view or hint, and
    // otherwise the progress at most every kLogEvery.
    constexpr auto kLogEvery = std::chrono::milliseconds(500);
    auto logged_at = std::chrono::steady_clock::now();
    bool enough = false;
    while (reader->Read(progress)) {
      // A new hint gets a line of its own above the progress line, which a
      // terminal rewrites in place (a log gets it when the views change).
      const bool new_hint = !progress->hint().empty() && progress->hint() != shown_hint;
      if (new_hint) {
        std::cerr << (tty ? "\r\x1b[K" : "")
                  << fmt::format("hint: {} ({:.0f} s without a view)\n", progress->hint(),
                                 progress->seconds_without_view());
      }
      shown_hint = progress->hint();
      if (tty) {
        std::cerr << "\r" << ProgressLine(*progress) << "\x1b[K" << std::flush;
      } else if (progress->views_accepted() != shown_views || new_hint ||
                 std::chrono::steady_clock::now() - logged_at >= kLogEvery) {
        std::cerr << ProgressLine(*progress) << "\n";
        logged_at = std::chrono::steady_clock::now();
      }
      shown_views = progress->views_accepted();
      if (progress->enough_views()) {
        enough = true;
        break;
      }
    }
    if (tty) std::cerr << "\n";
    context.TryCancel();
    *status = reader->Finish();
    interrupts_->Watch(nullptr);
    return enough;
  }

  grpc::Status Solve(v1::CalibrationResult* result) {
    v1::SolveRequest request;
    request.set_session_id(session_.session_id());
    return Interruptible(&v1::CalibrationService::Stub::Solve, request, result);
  }

  grpc::Status Commit(v1::Calibration* calibration) {
    v1::CommitRequest request;
    request.set_session_id(session_.session_id());
    return Interruptible(&v1::CalibrationService::Stub::Commit, request, calibration);
  }

  void Close() {
    if (!open_) return;
    open_ = false;
    CallContext context;
    v1::CloseSessionRequest request;
    request.set_session_id(session_.session_id());
    v1::CloseSessionResponse response;
    const grpc::Status status = stub_->CloseSession(&context, request, &response);
    if (!status.ok()) {
      std::cerr << fmt::format("iris calibrate: closing session {}: {}\n", session_.session_id(),
                               DescribeStatus(status));
    }
  }

  const v1::Session& session() const { return session_; }

 private:
  // A unary call that Ctrl-C cancels.
  template <typename Request, typename Response>
  grpc::Status Interruptible(grpc::Status (v1::CalibrationService::Stub::*method)(
                                 grpc::ClientContext*, const Request&, Response*),
                             const Request& request, Response* response) {
    CallContext context;
    interrupts_->Watch(&context);
    const grpc::Status status = (stub_->*method)(&context, request, response);
    interrupts_->Watch(nullptr);
    return status;
  }

  v1::CalibrationService::Stub* stub_;
  InterruptWatcher* interrupts_;
  v1::Session session_;
  bool open_ = false;
};

absl::Status WriteText(const std::string& path, const std::string& text) {
  return calib::WriteFileAtomically(path, text);
}

}  // namespace

void AddLiveCalibrateOptions(CLI::App* calibrate, LiveCalibrateOptions* options) {
  auto* camera = calibrate->add_option(
      "--camera", options->camera_id,
      "Calibrate this camera of an irisd live (e.g. cam0; see `iris cameras`) instead of "
      "--images");
  if (CLI::Option* images = calibrate->get_option_no_throw("--images")) {
    camera->excludes(images);
  }
  calibrate
      ->add_option("--views", options->views,
                   "Live: views to collect before solving (3..200); auto capture takes a view "
                   "when the board is sharp, still and new")
      ->check(CLI::Range(3, 200))
      ->capture_default_str();
  calibrate->add_flag("--no-commit", options->no_commit,
                      "Live: solve and report, but do not store the result in irisd");
  calibrate->add_flag("--take-over", options->take_over,
                      "Live: close the camera's current session (e.g. of a client that died) "
                      "and start this one");
  calibrate->add_option("--timeout", options->timeout_s, "Live: seconds to collect the views")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  AddClientOptions(calibrate, &options->client);
}

int RunLiveCalibrate(const LiveCalibrateOptions& live, const SharedCalibrateOptions& shared) {
  if (shared.target_path.empty()) {
    return Fail(2, "--camera needs --target target.yaml (Kalibr's format)");
  }
  std::ifstream target_file(shared.target_path);
  if (!target_file) return Fail(2, fmt::format("cannot read --target {}", shared.target_path));
  std::stringstream target_text;
  target_text << target_file.rdbuf();
  if (auto parsed = geometry::ParseTargetYaml(target_text.str()); !parsed.ok()) {
    return Fail(2, fmt::format("--target {}: {}", shared.target_path,
                               std::string(parsed.status().message())));
  }
  absl::StatusOr<geometry::ModelId> model = geometry::ParseModelName(shared.model);
  if (!model.ok()) {
    return Fail(2, fmt::format("--model {}: a live session solves one model ({})", shared.model,
                               geometry::ModelNameList()));
  }
  v1::CreateSessionRequest request;
  request.set_camera_id(live.camera_id);
  request.mutable_target()->set_target_yaml(target_text.str());
  request.set_target_views(live.views);
  request.set_take_over(live.take_over);
  v1::CalibrationOptions* options = request.mutable_options();
  options->set_model(std::string(geometry::ModelName(*model)));
  options->set_fix_principal_point(shared.fix_principal_point);
  options->set_fix_aspect_ratio(shared.fix_aspect_ratio);
  const std::vector<std::string> names = calib::ParameterNames(*model);
  for (const std::string& term : shared.fixed_terms) {
    const auto it = std::find(names.begin() + 4, names.end(), term);
    if (it == names.end()) {
      return Fail(2, fmt::format("--fix-{}: {} has no term {}", term, shared.model, term));
    }
    options->add_fixed_distortion(int(it - names.begin()) - 4);
  }

  InterruptWatcher interrupts;
  auto channel = MakeChannel(live.client);
  if (channel == nullptr) return 2;
  auto stub = v1::CalibrationService::NewStub(channel);
  LiveSession session(stub.get(), &interrupts);
  if (grpc::Status status = session.Create(request); !status.ok()) {
    return Fail(interrupts.interrupted() ? 130 : ExitCodeOf(status),
                fmt::format("{}: {}", live.client.server, DescribeStatus(status)));
  }
  std::cerr << fmt::format(
      "session {} on {} ({}x{}): show the board, hold it still at each pose, vary position and "
      "tilt\n",
      session.session().session_id(), live.camera_id, session.session().width(),
      session.session().height());

  const auto start = std::chrono::steady_clock::now();
  v1::SessionProgress progress;
  grpc::Status watch_status;
  const bool enough = session.Collect(live.timeout_s, &progress, &watch_status);
  const double collect_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (interrupts.interrupted()) return Fail(130, "interrupted; the session is closed");
  if (!enough) {
    if (watch_status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      return Fail(1, fmt::format("only {} of {} views after {:.0f} s (--timeout); rejected: {}",
                                 progress.views_accepted(), live.views, live.timeout_s,
                                 Rejections(progress)));
    }
    return Fail(1, fmt::format("the session ended: {}", DescribeStatus(watch_status)));
  }

  v1::CalibrationResult result;
  if (grpc::Status status = session.Solve(&result); !status.ok()) {
    if (interrupts.interrupted()) return Fail(130, "interrupted; the session is closed");
    return Fail(1, fmt::format("solve: {}", DescribeStatus(status)));
  }
  PrintSummary(session.session(), progress, result, collect_s);

  absl::StatusOr<calib::CalibrationRecord> record = RecordOf(result);
  if (!record.ok()) return Fail(1, std::string(record.status().message()));
  for (const auto& [path, text] : {std::pair{shared.out_json, calib::ToJson(*record)},
                                   std::pair{shared.out_yaml, calib::ToOpenCvYaml(*record)},
                                   std::pair{shared.out_ros, calib::ToRosYaml(*record)}}) {
    if (path.empty()) continue;
    if (absl::Status s = WriteText(path, text); !s.ok()) {
      return Fail(1, std::string(s.message()));
    }
    std::cout << "wrote    " << path << "\n";
  }

  if (live.no_commit) {
    std::cout << "not committed (--no-commit)\n";
    return 0;
  }
  v1::Calibration committed;
  if (grpc::Status status = session.Commit(&committed); !status.ok()) {
    if (interrupts.interrupted()) return Fail(130, "interrupted; the session is closed");
    return Fail(1, fmt::format("commit: {}", DescribeStatus(status)));
  }
  std::cout << fmt::format("committed {} {}x{} as version {}\n", committed.serial(),
                           committed.width(), committed.height(), committed.version());
  return 0;
}

}  // namespace iris::cli
