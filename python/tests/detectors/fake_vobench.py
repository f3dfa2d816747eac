"""A stand-in for the vobench binary's `run --detector external:NAME --detector-command CMD`,
for testing the Python side before the Rust harness lands: it starts the command as the
harness would (split shell-style, no shell), checks the handshake, sends a few synthetic gray
images, checks the replies by docs/external-detectors.md, and writes a --stats file and the
--out trajectory. `run --help` mentions --detector-command. Exit 1 with "error: ..." on a
fault, as the CLI does."""

import argparse
import json
import math
import os
import shlex
import struct
import subprocess
import sys


def fail(message):
    print(f"error: {message}", file=sys.stderr)
    sys.exit(1)


def read_exact(stream, n):
    data = b""
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            fail(f"the detector exited (read {len(data)} of {n} bytes)")
        data += chunk
    return data


def image(width, height, k):
    # a checkerboard that moves by k pixels: corners everywhere
    rows = []
    for y in range(height):
        rows.append(bytes(255 if ((x + k) // 16 + y // 16) % 2 else 30 for x in range(width)))
    return b"".join(rows)


def main():
    if sys.argv[1:2] != ["run"]:
        fail("fake vobench: only `run` is implemented")
    if "--help" in sys.argv:
        print("Usage: vobench run [OPTIONS] --out <OUT>\n      --detector-command <COMMAND>\n")
        return
    p = argparse.ArgumentParser()
    p.add_argument("cmd")
    p.add_argument("--detector", required=True)
    p.add_argument("--detector-command")
    p.add_argument("--out", required=True)
    p.add_argument("--stats")
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--last", type=int, default=2)
    p.add_argument("--kitti")
    p.add_argument("--sequence")
    a = p.parse_args()
    if not a.detector.startswith("external:"):
        fail("fake vobench: only external detectors")
    name = a.detector[len("external:"):]
    argv = shlex.split(a.detector_command)
    child = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             env={**os.environ, "VOBENCH_DETECTOR_PROTOCOL": "1"})
    hello = json.loads(child.stdout.readline())
    if hello.get("protocol") != "vobench-detector" or hello.get("version") != 1:
        fail(f"bad handshake {hello}")
    if hello["name"] != name:
        fail(f"handshake name {hello['name']!r}, configured {name!r}")
    kind, length = hello["descriptor"]["kind"], hello["descriptor"]["length"]
    width, height = 160, 96
    frames = []
    for seq, k in enumerate(range(a.first, a.last + 1)):
        child.stdin.write(b"VBIM" + struct.pack("<IIII", seq, width, height, 1) + image(width, height, k))
        child.stdin.flush()
        magic, rseq, status = struct.unpack("<4sII", read_exact(child.stdout, 12))
        if magic != b"VBKP" or rseq != seq:
            fail(f"garbage: magic {magic!r}, sequence {rseq} (expected {seq})")
        if status == 1:
            (count,) = struct.unpack("<I", read_exact(child.stdout, 4))
            message = read_exact(child.stdout, count).decode()
            child.kill()
            fail(f"external detector {name} ({a.detector_command}) failed on frame {k}: {message}")
        n, rlength, ms = struct.unpack("<IId", read_exact(child.stdout, 16))
        if rlength != length:
            fail(f"descriptor length {rlength}, handshake {length}")
        kps = read_exact(child.stdout, 24 * n)
        for i in range(n):
            x, y, size, angle, response, octave = struct.unpack_from("<fffffi", kps, 24 * i)
            if not (-0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5 and math.isfinite(size)):
                fail(f"keypoint {i}: ({x}, {y})")
        read_exact(child.stdout, n * length * (1 if kind == "binary" else 4))
        frames.append({"frame": k, "keypoints_left": n, "external_detector_ms": ms})
    child.stdin.close()
    rc = child.wait(timeout=5)
    if rc != 0:
        fail(f"the detector exited with {rc} after end of input")
    with open(a.out, "w") as f:
        for _ in frames:
            f.write("1 0 0 0 0 1 0 0 0 0 1 0\n")
    if a.stats:
        with open(a.stats, "w") as f:
            json.dump({"dataset": "fake", "summary": {"frames": len(frames), "lost_frames": 0,
                       "mean_keypoints_left": sum(fr["keypoints_left"] for fr in frames) / len(frames),
                       "median_frame_ms": 1.0},
                       "accuracy": None, "frames": frames, "detector_command": argv}, f)


if __name__ == "__main__":
    main()
