"""A real RTSP server for the camera tests: GStreamer's RTSP server (Debian's
gir1.2-gst-rtsp-server-1.0) serving H.264 on 127.0.0.1: a live test pattern, or with
`--file VIDEO` a video file played once at its own rate from the first client's connect
(any container and codec Debian's base and good plugins decode, e.g. MJPEG in AVI).

Run with the system Python, which has Debian's GObject bindings (`python3-gi`), not the
project's virtual environment:

    /usr/bin/python3 tests/edge/rtsp_server.py --port 8554 --path /cam --size 640x480

It prints `ready rtsp://127.0.0.1:PORT/PATH` once the server listens, and serves until
SIGTERM or SIGINT. Every client shares one encoder (`shared`), as a CCTV camera does.
"""

from __future__ import annotations

import argparse
import signal
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtspServer  # noqa: E402


def pipeline(width: int, height: int, fps: int, file: str | None = None) -> str:
    """The media's launch line: a moving test pattern (or `file`, decoded), encoded for low
    latency, a key frame every second so a client that joins late decodes within a second."""
    source = (
        f"filesrc location={file} ! decodebin ! videoconvert"
        if file is not None
        else f"videotestsrc is-live=true pattern=ball ! video/x-raw,width={width},"
        f"height={height},framerate={fps}/1"
    )
    return (
        f"( {source} ! x264enc tune=zerolatency speed-preset=ultrafast key-int-max={fps} "
        "! rtph264pay name=pay0 pt=96 )"
    )


def main() -> int:
    """Serve until told to stop."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--path", default="/cam")
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--fps", type=int, default=15)
    parser.add_argument("--file", help="serve this video file once instead of the pattern")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    Gst.init(None)
    server = GstRtspServer.RTSPServer()
    server.set_address("127.0.0.1")
    server.set_service(str(args.port))
    factory = GstRtspServer.RTSPMediaFactory()
    factory.set_launch(pipeline(width, height, args.fps, args.file))
    factory.set_shared(True)
    server.get_mount_points().add_factory(args.path, factory)
    if server.attach(None) == 0:
        print(f"cannot listen on 127.0.0.1:{args.port}", file=sys.stderr)
        return 1
    loop = GLib.MainLoop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        GLib.unix_signal_add(GLib.PRIORITY_DEFAULT, sig, loop.quit)
    print(f"ready rtsp://127.0.0.1:{args.port}{args.path}", flush=True)
    loop.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
