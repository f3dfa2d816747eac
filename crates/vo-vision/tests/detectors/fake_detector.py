#!/usr/bin/env python3
"""A detector for the protocol's tests (docs/external-detectors.md), standard library only.

    fake_detector.py MODE [AFTER [NAME]]

It answers a fixed grid of keypoints with 32-byte binary descriptors (its handshake names it
NAME, default "fake"); MODE makes it misbehave from image AFTER on (default 0):

  ok            answer every image (the cost measurement's fixed detector)
  exit          exit with status 3 after writing a line to standard error
  hang          sleep forever instead of answering
  garbage       write text instead of a reply
  nan           a keypoint at NaN
  outside       a keypoint right of the image
  length        descriptors of 16 bytes (the handshake says 32)
  zero          no keypoints
  fail          a status-1 reply ("no texture here")
  version       a handshake of protocol version 99 (before any image)
  name          a handshake naming another detector
  silent        no handshake at all (sleeps)
  spawn         starts a grandchild that sleeps and writes its pid to $FAKE_PIDFILE (to check
                that nothing outlives the harness)
  close-stdin   close its standard input, answer, then sleep (the harness's next write
                meets a pipe nobody reads)
  sleep-ms=N    answer every image after N ms
"""

import os
import struct
import sys
import time

MODE = sys.argv[1] if len(sys.argv) > 1 else "ok"
AFTER = int(sys.argv[2]) if len(sys.argv) > 2 else 0
LENGTH = 32
out = sys.stdout.buffer
inp = sys.stdin.buffer

if MODE == "silent":
    time.sleep(3600)
if MODE == "spawn":
    import subprocess

    child = subprocess.Popen(["sleep", "3600"])
    with open(os.environ["FAKE_PIDFILE"], "w") as f:
        f.write("%d %d\n" % (os.getpid(), child.pid))
version = 99 if MODE == "version" else 1
NAME = sys.argv[3] if len(sys.argv) > 3 else "fake"
name = "someone-else" if MODE == "name" else NAME
out.write(
    (
        '{"protocol": "vobench-detector", "version": %d, "name": "%s", '
        '"descriptor": {"kind": "binary", "length": %d, "norm": "hamming"}}\n'
        % (version, name, LENGTH)
    ).encode()
)
out.flush()


def read_exact(n):
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = inp.readinto(view[got:])
        if not k:
            return None
        got += k
    return buf


def grid(width, height, step=16):
    return [(float(x), float(y)) for y in range(8, height - 8, step) for x in range(8, width - 8, step)]


image = 0
cached = {}
while True:
    header = read_exact(20)
    if header is None:
        sys.exit(0)
    magic, seq, width, height, channels = struct.unpack("<4sIIII", header)
    if magic != b"VBIM":
        sys.stderr.write("bad request magic %r\n" % magic)
        sys.exit(2)
    if read_exact(width * height * channels) is None:
        sys.exit(0)
    bad = image >= AFTER
    image += 1
    if bad and MODE == "close-stdin":
        os.close(0)
    if bad and MODE == "exit":
        sys.stderr.write("fake detector: giving up on purpose\n")
        sys.stderr.flush()
        sys.exit(3)
    if bad and MODE == "hang":
        time.sleep(3600)
    if bad and MODE == "garbage":
        out.write(b"hello from a print() call\n" * 4)
        out.flush()
        continue
    if bad and MODE == "fail":
        message = b"no texture here"
        out.write(struct.pack("<4sIII", b"VBKP", seq, 1, len(message)) + message)
        out.flush()
        continue
    if MODE.startswith("sleep-ms="):
        time.sleep(int(MODE.split("=")[1]) / 1000.0)
    points = [] if (bad and MODE == "zero") else grid(width, height)
    if bad and MODE == "nan":
        points[1] = (float("nan"), 10.0)
    if bad and MODE == "outside":
        points[2] = (float(width) + 3.0, 10.0)
    length = 16 if (bad and MODE == "length") else LENGTH
    key = (width, height, len(points), length, MODE if bad else "ok")
    body = cached.get(key)
    if body is None:
        kps = b"".join(struct.pack("<fffffi", x, y, 7.0, -1.0, 1.0, 0) for x, y in points)
        desc = b"".join(bytes(((i * 7 + j) & 0xFF for j in range(length))) for i in range(len(points)))
        body = struct.pack("<II", len(points), length), kps + desc
        cached[key] = body
    counts, rest = body
    out.write(struct.pack("<4sII", b"VBKP", seq, 0) + counts + struct.pack("<d", 0.0) + rest)
    out.flush()
    if bad and MODE == "close-stdin":
        time.sleep(3600)
