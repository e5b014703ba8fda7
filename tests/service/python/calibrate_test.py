"""A whole live calibration from Python: the generated iris.v1 stubs (Debian's
python3-grpcio) drive a CalibrationService session on irisd's simulated
camera, check the result against the simulator's truth (the URI's
parameters), commit it, and read it back from the IntrinsicsService.

Run by CTest with PYTHONPATH set to the generated stubs:
    python3 calibrate_test.py /path/to/irisd
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

import grpc

from iris.v1 import calibration_pb2, calibration_pb2_grpc, camera_pb2, camera_pb2_grpc

IRISD = None  # set from argv in __main__
TRUTH = {"fx": 480.0, "fy": 482.0, "cx": 318.0, "cy": 241.0, "k1": -0.1, "k2": 0.02}
# How many times slower this build runs than a release one (sanitizers): each
# view is held that much longer, and the collection may take that much longer.
TIME_SCALE = int(os.environ.get("IRIS_TEST_TIME_SCALE", "1"))
CAMERA = ("sim:checkerboard?width=640&height=480&fx={fx}&fy={fy}&cx={cx}&cy={cy}"
          "&dist={k1},{k2},0,0,0&fps=30&hold={hold}&blur=0.5&noise=1&seed=21").format(
              hold=3 * TIME_SCALE, **TRUTH)
TARGET_YAML = """target_type: checkerboard
targetCols: 9
targetRows: 6
rowSpacingMeters: 0.03
colSpacingMeters: 0.03
"""


class CalibrateFromPythonTest(unittest.TestCase):
    def setUp(self):
        self.store = tempfile.mkdtemp(prefix="iris_python_store_")
        self.irisd = subprocess.Popen(
            [IRISD, "--listen", "127.0.0.1:0", "--camera", CAMERA, "--store", self.store],
            stdout=subprocess.PIPE, text=True)
        first_line = self.irisd.stdout.readline()
        match = re.search(r"\(port (\d+)\)", first_line)
        if not match:
            self.irisd.kill()
            raise RuntimeError(f"irisd said: {first_line!r}")
        self.channel = grpc.insecure_channel(f"127.0.0.1:{match.group(1)}")
        self.calibration = calibration_pb2_grpc.CalibrationServiceStub(self.channel)
        self.intrinsics = calibration_pb2_grpc.IntrinsicsServiceStub(self.channel)
        self.cameras = camera_pb2_grpc.CameraServiceStub(self.channel)

    def tearDown(self):
        self.channel.close()
        self.irisd.terminate()
        self.irisd.wait(timeout=10)
        self.irisd.stdout.close()
        shutil.rmtree(self.store)

    def test_a_whole_session_recovers_the_lens_and_stores_it(self):
        request = calibration_pb2.CreateSessionRequest(
            camera_id="cam0", target_views=12,
            options=calibration_pb2.CalibrationOptions(model="radtan5"))
        request.target.target_yaml = TARGET_YAML
        session = self.calibration.CreateSession(request, timeout=10)
        self.assertEqual((session.width, session.height), (640, 480))

        start = time.monotonic()
        watch = self.calibration.WatchSession(
            calibration_pb2.WatchSessionRequest(session_id=session.session_id),
            timeout=60 * TIME_SCALE)
        progress = None
        for progress in watch:
            if progress.enough_views:
                break
        watch.cancel()
        collect_s = time.monotonic() - start
        self.assertIsNotNone(progress)
        self.assertTrue(progress.enough_views)
        self.assertEqual(progress.views_accepted, 12)
        self.assertGreater(progress.coverage.image_fraction, 0.2)

        result = self.calibration.Solve(
            calibration_pb2.SolveRequest(session_id=session.session_id), timeout=30 * TIME_SCALE)
        values = {p.name: p.value for p in result.parameters}
        for name in ("fx", "fy"):
            self.assertAlmostEqual(values[name], TRUTH[name], delta=0.005 * TRUTH[name])
        for name in ("cx", "cy"):
            self.assertAlmostEqual(values[name], TRUTH[name], delta=3.0)
        self.assertAlmostEqual(values["k1"], TRUTH["k1"], delta=0.02)
        calibration = result.calibration
        self.assertEqual(calibration.distortion_model, "plumb_bob")
        self.assertEqual(list(calibration.k)[:3], [values["fx"], 0.0, values["cx"]])
        self.assertLess(calibration.rms_px, 0.3)
        print(f"python: 12 views in {collect_s:.1f} s; fx {values['fx']:.2f} (truth "
              f"{TRUTH['fx']}), fy {values['fy']:.2f} (truth {TRUTH['fy']}), rms "
              f"{calibration.rms_px:.3f} px", file=sys.stderr)

        committed = self.calibration.Commit(
            calibration_pb2.CommitRequest(session_id=session.session_id), timeout=10)
        self.assertEqual(committed.version, 1)
        self.calibration.CloseSession(
            calibration_pb2.CloseSessionRequest(session_id=session.session_id), timeout=10)

        stored = self.intrinsics.GetCalibration(
            calibration_pb2.GetCalibrationRequest(camera_id="cam0"), timeout=10)
        self.assertEqual(stored, committed)
        exported = self.intrinsics.ExportCalibration(
            calibration_pb2.ExportCalibrationRequest(
                which=calibration_pb2.GetCalibrationRequest(camera_id="cam0"),
                format=calibration_pb2.EXPORT_FORMAT_ROS_YAML), timeout=10)
        self.assertIn("image_width: 640", exported.text)
        self.assertIn("distortion_model: plumb_bob", exported.text)
        cameras = self.cameras.ListCameras(camera_pb2.ListCamerasRequest(), timeout=10)
        self.assertTrue(cameras.cameras[0].calibrated)

    def test_errors_have_their_codes(self):
        request = calibration_pb2.CreateSessionRequest(camera_id="cam0")
        request.target.checkerboard.cols = 0
        with self.assertRaises(grpc.RpcError) as raised:
            self.calibration.CreateSession(request, timeout=10)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        with self.assertRaises(grpc.RpcError) as raised:
            self.calibration.Solve(calibration_pb2.SolveRequest(session_id="nope"), timeout=10)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.NOT_FOUND)
        with self.assertRaises(grpc.RpcError) as raised:
            self.intrinsics.GetCalibration(
                calibration_pb2.GetCalibrationRequest(camera_id="cam0"), timeout=10)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.NOT_FOUND)
        self.assertEqual(len(self.cameras.ListCameras(camera_pb2.ListCamerasRequest(),
                                                      timeout=10).cameras), 1)


if __name__ == "__main__":
    IRISD = sys.argv.pop(1)
    unittest.main()
