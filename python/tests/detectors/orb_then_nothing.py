#!/usr/bin/env python3
"""The ORB example's detector, answering no keypoints from the image given on the command line
on (two images a stereo frame): a detector that finds nothing is a lost frame, not a fault."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
import orb_detector  # noqa: E402  (the example, with its Table 1 ORB)

from vobench.detector import serve  # noqa: E402

FROM_IMAGE = int(sys.argv[1])
seen = 0


def detect(image):
    global seen
    seen += 1
    if seen > FROM_IMAGE:
        return [], None
    return orb_detector.detect(image)


serve(detect, name="orb-then-nothing", descriptor=("binary", 32))
