#!/usr/bin/env python3
"""Write N synthetic 1920x1080 grey PNG frames for the detection benchmark:
3 black disks (radius 12 px) joined by grey links, moving in a slow
oscillation, a 20 % illumination gradient, blur 1 px, noise 3 grey levels.

    scripts/make-bench-frames.py OUT_DIR [N=200]
    scripts/make-bench-frames.py OUT_DIR 3000 --video clip.mp4   # also an H.264 clip
"""
import math
import os
import subprocess
import sys

import cv2
import numpy as np


def frame(i, rng):
    h, w = 1080, 1920
    pts = []
    for k in range(3):
        a = 0.3 * math.sin(2 * math.pi * 0.9 * i / 30 + k)
        pts.append((600 + 300 * k + 40 * a, 540 + 120 * math.sin(a + k)))
    canvas = np.ones((h, w), np.float32)  # reflectance; anti-aliased, 4 fractional bits
    for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
        cv2.line(canvas, (int(x0 * 16), int(y0 * 16)), (int(x1 * 16), int(y1 * 16)), 0.6, 7, cv2.LINE_AA, 4)
    for x, y in pts:
        cv2.circle(canvas, (int(x * 16), int(y * 16)), 12 * 16, 0.1, -1, cv2.LINE_AA, 4)
    canvas = cv2.GaussianBlur(canvas, (0, 0), 1.0)
    light = 200.0 * (1.0 - 0.2 * np.arange(w, dtype=np.float32) / w)
    img = canvas * light[None, :] + rng.normal(0, 3, (h, w)).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def main():
    out = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    video = sys.argv[sys.argv.index("--video") + 1] if "--video" in sys.argv else None
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(1)
    base = [frame(i, rng) for i in range(min(n, 60))]
    for i in range(n):
        # 60 distinct frames repeated with fresh names: the decoder and the
        # detector do the same work on each, and making 3000 unique frames
        # would take longer than the benchmark
        cv2.imwrite(os.path.join(out, f"frame_{i:05d}.png"), base[i % len(base)])
    if video:
        subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-framerate", "30", "-i",
                        os.path.join(out, "frame_%05d.png"), "-c:v", "libx264", "-preset", "veryfast",
                        "-crf", "18", "-pix_fmt", "yuv420p", video], check=True)


if __name__ == "__main__":
    main()
