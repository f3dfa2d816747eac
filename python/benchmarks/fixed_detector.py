#!/usr/bin/env python3
"""A detector with a fixed answer, served by vobench.detector.serve: 2000 keypoints on a grid
inside the image with 32-byte binary descriptors (ORB's size), for the protocol's cost per
stereo pair (crates/vo-vision/examples/external_cost.rs; docs/performance.md). Its own time is
returning two prepared arrays, so nearly all of a round trip is the protocol's transport."""

from __future__ import annotations

import numpy as np

from vobench.detector import serve

KEYPOINTS = 2000
cache: dict = {}


def detect(image: np.ndarray):
    h, w = image.shape[:2]
    answer = cache.get((w, h))
    if answer is None:
        rng = np.random.default_rng(0)
        kps = np.zeros((KEYPOINTS, 6), np.float32)
        kps[:, 0] = rng.uniform(0, w - 1, KEYPOINTS)
        kps[:, 1] = rng.uniform(0, h - 1, KEYPOINTS)
        kps[:, 2] = 31.0
        kps[:, 3] = -1.0
        kps[:, 4] = 1.0
        desc = rng.integers(0, 256, (KEYPOINTS, 32), dtype=np.uint8)
        answer = cache[(w, h)] = (kps, desc)
    return answer


if __name__ == "__main__":
    serve(detect, name="fixed", descriptor=("binary", 32))
