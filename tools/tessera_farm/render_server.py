"""A farm worker's render child: the .blend opened once, then chunk after chunk on request,
so that a worker pays Blender's start-up and the file's opening once, not once a chunk.

    python -m tessera_farm.render_server FILE.blend -o PATTERN [--passes ...] [render options]
        --reply-fd N [--idle-exit SECONDS]

Requests come on stdin, a JSON line each: ``{"frames": "A-B", "report_file": PATH}``. Each
gets one reply line on file descriptor N (stdout carries Blender's own messages):
``{"done": [frames]}``, or ``{"error": "...", "disk_full": bool}`` when a frame did not
render or its files did not fit (the child goes on). The first line on N is ``{"ready": true}`` once the file is open, or
``{"error": ...}`` if it cannot be (the child then exits 2). End of stdin, SIGTERM, the
parent's death (child.stop_with_parent) or ``--idle-exit`` seconds without a request
end it; a frame being written when it stops leaves no file behind (the temporary file is
removed; the frame is rendered again by whoever takes the chunk next).
"""
from __future__ import annotations

import json
import os
import select
import sys

from tessera.post import DiskFull

from tessera_tools.pass_table import parse_passes
from tessera_tools.render_frames import FrameRenderer, RenderError, build_parser as render_parser, settings_from_args

IDLE_EXIT_SECONDS = 600.0


def build_parser():
    p = render_parser()
    p.prog = "python -m tessera_farm.render_server"
    p.add_argument("--reply-fd", type=int, required=True, help="the file descriptor replies are written to")
    p.add_argument("--idle-exit", type=float, default=IDLE_EXIT_SECONDS,
                   help="exit after this many seconds without a request (default: %(default)s)")
    return p


def serve(args) -> int:
    from tessera_addon.session import InputError  # noqa: PLC0415

    from .child import STOPPING, stop_with_parent  # noqa: PLC0415

    stop_with_parent()
    sys.stdout = Unfailing(sys.stdout)    # the log sits beside the frames: a full disk must not end the child
    replies = os.fdopen(args.reply_fd, "w", buffering=1)

    def send(message: dict) -> None:
        replies.write(json.dumps(message) + "\n")
        replies.flush()

    try:
        names = parse_passes(args.passes) if args.passes else ()
        renderer = FrameRenderer(args.file, args.output, names, settings_from_args(args))
    except (ValueError, InputError) as e:
        send({"error": str(e)})
        return 2
    send({"ready": True, "pid": os.getpid()})
    for line in requests(args.idle_exit):
        request = json.loads(line)
        try:
            done = renderer.render(request["frames"], log=print, report_file=request.get("report_file"))
        except (RenderError, ValueError, DiskFull) as e:
            if STOPPING.is_set():       # the engine ended the frame on our SIGTERM: stop, not the next request
                raise KeyboardInterrupt from None
            sys.stdout.flush()
            send({"error": str(e), "disk_full": isinstance(e, DiskFull)})
            continue
        sys.stdout.flush()
        send({"done": [f.number for f in done]})
    return 0


class Unfailing:
    """A text stream whose writes never raise: the child's log (its stdout) is written on
    the output's disk, and a log line that does not fit is lost, while the frame's own
    files, checked as they are written, say that the disk is full."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text):
        try:
            return self.stream.write(text)
        except OSError:
            return len(text)

    def flush(self):
        try:
            self.stream.flush()
        except OSError:
            pass

    def __getattr__(self, name):
        return getattr(self.stream, name)


def requests(idle_exit: float):
    """Request lines from stdin, read unbuffered (so select sees every one); ends at end of
    input or after ``idle_exit`` seconds without a byte."""
    pending = b""
    while True:
        while b"\n" in pending:
            line, pending = pending.split(b"\n", 1)
            yield line.decode()
        readable, _, _ = select.select([0], [], [], idle_exit)
        if not readable:
            return
        block = os.read(0, 65536)
        if not block:
            return
        pending += block


def main(argv=None) -> int:
    from tessera_tools.common import run_command  # noqa: PLC0415
    return run_command("render", serve, build_parser().parse_args(argv))


if __name__ == "__main__":
    from tessera_tools.common import exit_process
    exit_process(main())
