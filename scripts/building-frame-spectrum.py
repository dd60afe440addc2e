#!/usr/bin/env python3
"""The building-frame sway's spectrum, independent of modecap's fit
(BENCHMARKS.md, "building-frame"): the 28 x_px channels of tracks.csv,
each less its quadratic trend, their powers summed (unwindowed and Hann,
zero-padded to 2^18); prints the peak near 0.3 Hz and the power centroid
over +-0.01 and +-0.03 Hz, and the same without the trend removed.

    modecap track ../shared/real/building-frame --rig calibration/building-frame.toml --out out/bf
    python3 -m venv /tmp/bfs && /tmp/bfs/bin/pip install numpy
    /tmp/bfs/bin/python scripts/building-frame-spectrum.py out/bf/tracks.csv
"""
import collections
import csv
import sys

import numpy as np


def main(path):
    t, x = {}, collections.defaultdict(dict)
    with open(path) as f:
        for r in csv.DictReader(f):
            k = int(r["frame"])
            t[k] = float(r["time_s"])
            x[int(r["target"])][k] = float(r["x_px"])
    frames = sorted(t)
    T = np.array([t[k] for k in frames])
    raw = np.array([[x[c][k] for k in frames] for c in sorted(x)])
    dt = np.median(np.diff(T))
    n, N = len(T), 2**18
    f = np.fft.rfftfreq(N, dt)
    band = (f > 0.2) & (f < 0.4)
    A = np.vstack([np.ones_like(T), T, T**2]).T
    detrended = raw - (A @ np.linalg.lstsq(A, raw.T, rcond=None)[0]).T
    for name, X in [("quadratic trend removed", detrended), ("mean removed only", raw - raw.mean(axis=1, keepdims=True))]:
        for wname, w in [("unwindowed", np.ones(n)), ("Hann", np.hanning(n))]:
            P = sum(np.abs(np.fft.rfft(ch * w, N)) ** 2 for ch in X)
            i = np.argmax(P * band)
            cents = []
            for hw in (0.01, 0.03):
                b = (f > f[i] - hw) & (f < f[i] + hw)
                cents.append((f[b] * P[b]).sum() / P[b].sum())
            print(f"{name}, {wname}: peak {f[i]:.5f} Hz, centroid +-0.01 {cents[0]:.5f}, +-0.03 {cents[1]:.5f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/bf/tracks.csv")
