"""A test detector served with vobench.detector.serve; its behaviour is chosen by argv[1].

- binary: 3 keypoints (Nx6 array) at fixed places, 32-byte descriptors from the image
- float: cv2.KeyPoint-like objects (duck-typed), 64-float descriptors
- xy: Nx2 keypoints (defaults for size, angle, response, octave), binary 32
- empty: no keypoints
- raise: raises on any image whose first pixel is 255, else as binary
- fail: raises on every image
- badkp: a keypoint outside the image
- print: as binary, but prints to stdout (Python and file-descriptor level) first
"""

import os
import sys

import numpy as np

from vobench.detector import serve

MODE = sys.argv[1] if len(sys.argv) > 1 else "binary"


class FakeKeyPoint:
    def __init__(self, x, y, size, angle, response, octave):
        self.pt = (x, y)
        self.size = size
        self.angle = angle
        self.response = response
        self.octave = octave


def fixed_points(image):
    h, w = image.shape[:2]
    return np.array(
        [
            [0.0, 0.0, 7.0, -1.0, 0.5, 0],
            [w - 1.0, h - 1.0, 31.0, 90.0, 1.5, 3],
            [w / 2.0, h / 2.0, 12.0, 45.0, 2.5, -1],
        ]
    )


def binary_descriptors(image, n):
    first = int(image.flat[0])
    return np.array([[(first + i + j) % 256 for j in range(32)] for i in range(n)], dtype=np.uint8)


def detect(image):
    if MODE == "print":
        print("a print() from the detector")
        os.write(1, b"a write to fd 1 from the detector\n")
    if MODE == "empty":
        return np.empty((0, 2)), None
    if MODE == "fail":
        raise RuntimeError("this detector always fails")
    if MODE == "raise" and int(image.flat[0]) == 255:
        raise RuntimeError(f"boom on a {image.shape} image")
    if MODE == "badkp":
        h, w = image.shape[:2]
        return np.array([[1.0, 1.0], [w + 5.0, 2.0]]), np.zeros((2, 32), np.uint8)
    if MODE == "float":
        kps = [FakeKeyPoint(*row) for row in fixed_points(image)]
        desc = np.arange(3 * 64, dtype=np.float64).reshape(3, 64) / 100.0
        return kps, desc
    if MODE == "xy":
        kp = fixed_points(image)[:, :2]
        return kp, binary_descriptors(image, len(kp))
    kp = fixed_points(image)
    return kp, binary_descriptors(image, len(kp))


if __name__ == "__main__":
    descriptor = ("float", 64) if MODE == "float" else ("binary", 32)
    print("before serve: goes to the real stdout? no: serve has not started yet", file=sys.stderr)
    serve(detect, name=f"test-{MODE}", descriptor=descriptor)
