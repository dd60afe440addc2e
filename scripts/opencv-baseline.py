#!/usr/bin/env python3
"""The yardstick for `modecap detect`: a plain OpenCV-Python loop over a
directory of frames doing what a quick lab script does - read grey, fixed
threshold, connectedComponentsWithStats (8-connected), then a
background-subtracted grey-weighted centroid of each blob of plausible size.

    pip install opencv-python-headless numpy
    scripts/opencv-baseline.py FRAMES_DIR --level 100 --min-area 50 --max-area 2000 --out out.csv

One thread, like such scripts are usually written (cv2 may use its own
threads inside a call; set OPENCV_NUM_THREADS / cv2.setNumThreads to pin it).
"""
import argparse
import glob
import os
import sys

import cv2
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("frames")
    ap.add_argument("--level", type=int, default=100, help="dark if grey < level")
    ap.add_argument("--min-area", type=int, default=50)
    ap.add_argument("--max-area", type=int, default=2000)
    ap.add_argument("--out", default="-")
    ap.add_argument("--threads", type=int, default=None, help="cv2.setNumThreads")
    a = ap.parse_args()
    if a.threads is not None:
        cv2.setNumThreads(a.threads)
    files = sorted(glob.glob(os.path.join(a.frames, "*.png")))
    if not files:
        sys.exit(f"{a.frames}: no PNG files")
    out = sys.stdout if a.out == "-" else open(a.out, "w")
    out.write("frame,x_px,y_px,area_px\n")
    for i, f in enumerate(files):
        img = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
        if img is None:
            print(f"{f}: cannot read", file=sys.stderr)
            continue
        _, mask = cv2.threshold(img, a.level - 1, 255, cv2.THRESH_BINARY_INV)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for k in range(1, n):
            x, y, w, h, area = stats[k]
            if area < a.min_area or area > a.max_area:
                continue
            x0, y0 = max(x - 3, 0), max(y - 3, 0)
            x1, y1 = min(x + w + 3, img.shape[1]), min(y + h + 3, img.shape[0])
            crop = img[y0:y1, x0:x1].astype(np.float64)
            bg = np.percentile(crop, 90)
            wgt = np.clip(bg - crop, 0, None)
            s = wgt.sum()
            if s <= 0:
                continue
            ys, xs = np.mgrid[y0:y1, x0:x1]
            out.write(f"{i},{(wgt * xs).sum() / s:.4f},{(wgt * ys).sum() / s:.4f},{area}\n")
    if out is not sys.stdout:
        out.close()


if __name__ == "__main__":
    main()
