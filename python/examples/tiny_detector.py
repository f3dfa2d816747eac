#!/usr/bin/env python3
"""A tiny external detector for vobench, numpy only.

Keypoints: per 8x8 cell of the image, the pixel of strongest gradient magnitude, kept when it
is a local maximum of its 3x3 neighbourhood; the 2000 strongest. Descriptors: the 8x8 patch
around each keypoint, mean removed and scaled to unit L2 norm (64 floats).

    vobench run --detector external:tiny --detector-command "python3 python/examples/tiny_detector.py" --out traj.txt
"""

from __future__ import annotations

import numpy as np

from vobench.detector import serve

CELL = 8
PATCH = 8
MAX_KEYPOINTS = 2000
MIN_MAGNITUDE = 8.0  # grey levels per pixel


def detect(image: np.ndarray):
    gray = image if image.ndim == 2 else image.mean(axis=2)
    g = gray.astype(np.float32)
    h, w = g.shape
    gx = np.zeros_like(g)
    gy = np.zeros_like(g)
    gx[:, 1:-1] = (g[:, 2:] - g[:, :-2]) * 0.5
    gy[1:-1, :] = (g[2:, :] - g[:-2, :]) * 0.5
    mag = np.hypot(gx, gy)

    # 3x3 local maxima (ties kept): a separable max filter
    padded = np.pad(mag, 1, mode="constant")
    rows = np.maximum(np.maximum(padded[:, :-2], padded[:, 1:-1]), padded[:, 2:])
    neighbourhood = np.maximum(np.maximum(rows[:-2], rows[1:-1]), rows[2:])
    peak = (mag >= neighbourhood) & (mag >= MIN_MAGNITUDE)
    score = np.where(peak, mag, 0.0)

    # the strongest pixel per cell, within a margin that leaves room for the patch
    m = PATCH // 2
    gh, gw = (h - 2 * m) // CELL, (w - 2 * m) // CELL
    if gh <= 0 or gw <= 0:
        return np.empty((0, 2)), None
    cells = score[m : m + gh * CELL, m : m + gw * CELL].reshape(gh, CELL, gw, CELL)
    cells = cells.transpose(0, 2, 1, 3).reshape(gh, gw, CELL * CELL)
    best = cells.argmax(axis=2)
    best_score = np.take_along_axis(cells, best[..., None], axis=2)[..., 0]
    cy, cx = np.nonzero(best_score > 0)
    b = best[cy, cx]
    ys = m + cy * CELL + b // CELL
    xs = m + cx * CELL + b % CELL
    response = best_score[cy, cx]
    if len(response) > MAX_KEYPOINTS:
        keep = np.argsort(-response, kind="stable")[:MAX_KEYPOINTS]
        xs, ys, response = xs[keep], ys[keep], response[keep]

    # 8x8 patches around each keypoint, normalised
    offsets = np.arange(PATCH) - m
    rows = ys[:, None, None] + offsets[None, :, None]
    cols = xs[:, None, None] + offsets[None, None, :]
    patches = g[rows, cols].reshape(len(xs), PATCH * PATCH)
    patches -= patches.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(patches, axis=1, keepdims=True)
    descriptors = patches / np.maximum(norms, 1e-6)

    n = len(xs)
    keypoints = np.column_stack(
        [xs, ys, np.full(n, float(PATCH)), np.full(n, -1.0), response, np.zeros(n)]
    )
    return keypoints, descriptors.astype(np.float32)


if __name__ == "__main__":
    serve(detect, name="tiny", descriptor=("float", PATCH * PATCH))
