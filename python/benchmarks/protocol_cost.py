#!/usr/bin/env python3
"""The Python side's protocol cost per image: a 1241x376 gray KITTI-sized image, 2000
keypoints, 32-byte binary descriptors (the numbers python/README.md quotes).

    .venv-py/bin/python python/benchmarks/protocol_cost.py

- unpack: read and check a request's header, read the pixels into a new array (decode_request);
- pack: normalise, check and pack the reply (encode_reply), from an Nx6 float32 array, from an
  Nx2 float64 array (defaults filled in), and from 2000 cv2.KeyPoint-like objects;
- serve: serve()'s whole loop for one image in process (handshake included), with a detect
  that returns precomputed arrays;
- pipes: a round trip through real pipes to a detector subprocess (a fixed answer), as the
  harness sees it, minus nothing: OS pipe copies and the subprocess's wakeups included.
"""

from __future__ import annotations

import io
import json
import statistics
import struct
import subprocess
import sys
import textwrap
import time

import numpy as np

from vobench import detector as vd

W, H, N, L = 1241, 376, 2000, 32


def median_ms(fn, repeats=200):
    for _ in range(5):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


class Sink:
    def write(self, b):
        return len(b)

    def flush(self):
        pass


class KP:
    __slots__ = ("pt", "size", "angle", "response", "octave")

    def __init__(self, x, y):
        self.pt, self.size, self.angle, self.response, self.octave = (x, y), 31.0, 10.0, 0.5, 1


def main() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (H, W), dtype=np.uint8)
    request = vd.encode_request(0, img)
    kp6 = np.column_stack([rng.uniform(0, W - 1, N), rng.uniform(0, H - 1, N), np.full(N, 31.0),
                           rng.uniform(0, 360, N), rng.uniform(0, 1, N), rng.integers(0, 8, N)]).astype(np.float32)
    kp2 = kp6[:, :2].astype(np.float64)
    objs = [KP(float(x), float(y)) for x, y in kp2]
    desc = rng.integers(0, 256, (N, L), dtype=np.uint8)
    spec = ("binary", L)

    results = {
        "unpack (decode_request)": median_ms(lambda: vd.decode_request(io.BytesIO(request))),
        "pack, Nx6 float32 (encode_reply)": median_ms(lambda: vd.encode_reply(0, kp6, desc, 1.0, descriptor=spec, width=W, height=H)),
        "pack, Nx2 float64": median_ms(lambda: vd.encode_reply(0, kp2, desc, 1.0, descriptor=spec, width=W, height=H)),
        "pack, 2000 KeyPoint objects": median_ms(lambda: vd.encode_reply(0, objs, desc, 1.0, descriptor=spec, width=W, height=H), 50),
        "serve loop, one image (unpack + pack + handshake)": median_ms(
            lambda: vd.serve(lambda im: (kp6, desc), name="bench", descriptor=spec, stdin=io.BytesIO(request), stdout=Sink())
        ),
    }

    # Through pipes to a subprocess
    child_src = textwrap.dedent(f"""
        import numpy as np
        from vobench.detector import serve
        rng = np.random.default_rng(0)
        kp = np.column_stack([rng.uniform(0, {W - 1}, {N}), rng.uniform(0, {H - 1}, {N})])
        desc = rng.integers(0, 256, ({N}, {L}), dtype=np.uint8)
        serve(lambda im: (kp, desc), name="pipe", descriptor=("binary", {L}))
    """)
    child = subprocess.Popen([sys.executable, "-c", child_src], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    json.loads(child.stdout.readline())
    reply_size = 28 + N * 24 + N * L
    seq = [0]

    def round_trip():
        child.stdin.write(b"VBIM" + struct.pack("<IIII", seq[0], W, H, 1) + img.tobytes())
        child.stdin.flush()
        got = 0
        while got < reply_size:
            got += len(child.stdout.read1(reply_size - got))
        seq[0] += 1

    results["round trip through pipes (harness side in Python)"] = median_ms(round_trip, 100)
    child.stdin.close()
    child.wait()

    print(f"protocol cost per image: {W}x{H} gray, {N} keypoints, {L}-byte descriptors "
          f"(request {len(request)} B, reply {reply_size} B); medians")
    for k, v in results.items():
        print(f"  {k:55s} {v * 1e3:8.1f} us")


if __name__ == "__main__":
    main()
