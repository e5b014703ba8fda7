# Example irisd configuration (flags of the same name override it).
listen: 127.0.0.1:50051
# Cameras to open at start, by URI. `discover: true` also opens every camera
# the backends enumerate.
cameras:
  - "sim:checkerboard?fps=30&hold=5"
discover: false
# Calibrations, one JSON file per version, keyed by serial and resolution.
store: /var/lib/iris/store
# Streams per camera, and frames each stream holds while its client is busy
# (1: the newest only, least latency).
max_streams_per_camera: 32
stream_queue_frames: 1
# Frame calls one client connection may have open on one camera, and the
# seconds a stream may wait on a client that takes no frame (0: forever).
max_streams_per_client: 4
stream_idle_timeout_s: 30
# TLS and bearer-token authentication (both optional).
# tls_cert: /etc/iris/tls/server.crt
# tls_key: /etc/iris/tls/server.key
# token_file: /etc/iris/token
# Prometheus metrics at http://HOST:PORT/metrics (off when absent), and
# stderr as one JSON object a line for a log collector (default: text).
# metrics: 127.0.0.1:9464
# log_format: json
