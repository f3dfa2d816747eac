#!/usr/bin/env python3
"""ORB through OpenCV's Python bindings, as an external detector for vobench.

The parameters are the paper's Table 1 (vobench's own ORB: ``PAPER_ORB_*`` and
``impl Default for OrbParams`` in crates/vo-config/src/detector.rs): 10 000 features, scale
factor 1.2, 8 levels, edge threshold 31, first level 0, WTA_K 2, Harris score (Section 2.2),
patch size 31, FAST threshold 20. OpenCV runs on one thread, as vobench's
``--opencv-threads 1`` default, so the timings compare.

Needs ``opencv-python-headless`` (``scripts/python-setup.sh`` pins 4.6.0.66, the system
OpenCV vobench links):

    vobench run --detector external:orb-python --detector-command "python3 python/examples/orb_detector.py" --out traj.txt
"""

from __future__ import annotations

import cv2
import numpy as np

from vobench.detector import serve

cv2.setNumThreads(1)

ORB = cv2.ORB_create(
    nfeatures=10_000,
    scaleFactor=1.2,
    nlevels=8,
    edgeThreshold=31,
    firstLevel=0,
    WTA_K=2,
    scoreType=cv2.ORB_HARRIS_SCORE,
    patchSize=31,
    fastThreshold=20,
)


def detect(image: np.ndarray):
    keypoints, descriptors = ORB.detectAndCompute(image, None)
    if descriptors is None:  # no keypoints
        return [], None
    # cv2.KeyPoint objects are accepted as they are (pt, size, angle, response, octave).
    return keypoints, descriptors


if __name__ == "__main__":
    serve(detect, name="orb-python", descriptor=("binary", 32))
