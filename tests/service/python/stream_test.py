"""irisd from Python: the generated iris.v1 stubs (Debian's python3-grpcio)
against the irisd binary on a free port of 127.0.0.1, on a simulated camera.

Run by CTest with PYTHONPATH set to the generated stubs:
    python3 stream_test.py /path/to/irisd
"""

import re
import struct
import subprocess
import sys
import unittest

import grpc

from iris.v1 import camera_pb2, camera_pb2_grpc, common_pb2

IRISD = None  # set from argv in __main__
CAMERA = ("sim:checkerboard?width=640&height=480&fx=500&fy=500&fps=60"
          "&noise=0&shot_noise=0&hold=1000000")
# Frames are sent whole: raise gRPC's 4 MiB default receive limit.
CHANNEL_OPTIONS = [("grpc.max_receive_message_length", 64 << 20)]


class IrisdStreamTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.irisd = subprocess.Popen(
            [IRISD, "--listen", "127.0.0.1:0", "--camera", CAMERA],
            stdout=subprocess.PIPE, text=True)
        first_line = cls.irisd.stdout.readline()
        match = re.search(r"\(port (\d+)\)", first_line)
        if not match:
            cls.irisd.kill()
            raise RuntimeError(f"irisd said: {first_line!r}")
        cls.channel = grpc.insecure_channel(f"127.0.0.1:{match.group(1)}",
                                            options=CHANNEL_OPTIONS)
        cls.stub = camera_pb2_grpc.CameraServiceStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        cls.irisd.terminate()
        cls.irisd.wait(timeout=10)
        cls.irisd.stdout.close()

    def test_lists_the_camera(self):
        response = self.stub.ListCameras(camera_pb2.ListCamerasRequest(), timeout=10)
        self.assertEqual([c.id for c in response.cameras], ["cam0"])
        self.assertTrue(response.cameras[0].connected)
        self.assertFalse(response.cameras[0].calibrated)

    def test_streams_raw_frames_of_the_right_size_in_sequence(self):
        request = camera_pb2.StreamFramesRequest(camera_id="cam0")
        stream = self.stub.StreamFrames(request, timeout=10)
        sequences = []
        for frame in stream:
            self.assertEqual(frame.encoding, camera_pb2.ENCODING_RAW)
            self.assertEqual(frame.pixel_format, common_pb2.PIXEL_FORMAT_MONO8)
            self.assertEqual((frame.width, frame.height, frame.stride), (640, 480, 640))
            self.assertEqual(len(frame.data), frame.stride * frame.height)
            self.assertGreaterEqual(frame.sent_timestamp_ns, frame.host_timestamp_ns)
            sequences.append(frame.sequence)
            if len(sequences) == 30:
                break
        stream.cancel()
        self.assertEqual(len(sequences), 30)
        self.assertEqual(sequences, sorted(set(sequences)))

    def test_grabs_a_png_of_half_size(self):
        options = camera_pb2.FrameOptions(encoding=camera_pb2.ENCODING_PNG, scale=0.5)
        frame = self.stub.GrabFrame(
            camera_pb2.GrabFrameRequest(camera_id="cam0", options=options), timeout=10)
        self.assertEqual(frame.data[:8], b"\x89PNG\r\n\x1a\n")
        width, height = struct.unpack(">II", frame.data[16:24])  # IHDR
        self.assertEqual((width, height), (320, 240))

    def test_bad_options_are_invalid_argument(self):
        options = camera_pb2.FrameOptions(scale=2)
        with self.assertRaises(grpc.RpcError) as raised:
            self.stub.GrabFrame(camera_pb2.GrabFrameRequest(camera_id="cam0", options=options),
                                timeout=10)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("scale", raised.exception.details())

    def test_reflection_lists_the_camera_service(self):
        # Debian ships no grpc_reflection module: speak the protocol by hand.
        # ServerReflectionRequest{list_services: ""} is field 7, length 0.
        call = self.channel.stream_stream(
            "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo")
        responses = call(iter([b"\x3a\x00"]), timeout=10)
        answer = next(responses)
        responses.cancel()
        self.assertIn(b"iris.v1.CameraService", answer)
        self.assertIn(b"grpc.health.v1.Health", answer)


if __name__ == "__main__":
    IRISD = sys.argv.pop(1)
    unittest.main()
