#!/usr/bin/env python3
"""How much of the true depth range a trained DispNet spans (a diagnostic for
experiments, not part of the product; numpy only, so it runs on Debian's
/usr/bin/python3 without OpenCV or PIL).

  /usr/bin/python3 scripts/depth_range.py DEMO_OUT [IMAGES] [--bins]

DEMO_OUT is a `sfmlearner demo --out` folder (eval_depth/predictions.npy and
per_image.csv, the world's dense ground_truth/depth_02). For the first IMAGES
test images (8) it fits log(predicted depth) = k log(true depth) + c over the
pixels with a true depth under 80 m and prints k: 1 is the true range (up to
the scale that median scaling removes), k < 1 a depth map compressed towards
its mean, 0 a constant (the mean-depth baseline's shape). With --bins it
also prints abs_rel by true depth (0-5-10-20-40-80 m) after median scaling per
image, and each bin's share of the pixels and of the error.
"""
import struct
import sys
import zlib

import numpy as np


def read_png(path):
    """8-bit RGB/RGBA/gray or 16-bit gray PNG, without interlacing."""
    data = open(path, "rb").read(); pos = 8; idat = b""
    while pos < len(data):
        ln, = struct.unpack(">I", data[pos:pos+4]); typ = data[pos+4:pos+8]; body = data[pos+8:pos+8+ln]; pos += 12 + ln
        if typ == b"IHDR": w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
        elif typ == b"IDAT": idat += body
    bpp = {(8,2):3,(8,6):4,(16,0):2,(8,0):1}[(depth,ctype)]
    raw = zlib.decompress(idat); stride = w * bpp
    out = np.zeros((h, stride), np.int32); prev = np.zeros(stride, np.int32); p = 0
    for y in range(h):
        f = raw[p]; line = np.frombuffer(raw[p+1:p+1+stride], np.uint8).astype(np.int32); p += 1 + stride
        if f == 0: cur = line
        elif f == 2: cur = (line + prev) & 255
        else:
            cur = np.zeros(stride, np.int32)
            for i in range(stride):
                a = cur[i-bpp] if i >= bpp else 0; b = prev[i]; cc = prev[i-bpp] if i >= bpp else 0
                if f == 1: pr = a
                elif f == 3: pr = (a + b) // 2
                else:
                    pa, pb, pc = abs(b - cc), abs(a - cc), abs(a + b - 2 * cc)
                    pr = a if pa <= pb and pa <= pc else (b if pb <= pc else cc)
                cur[i] = (line[i] + pr) & 255
        out[y] = cur; prev = cur
    if depth == 16: return (out[:, 0::2] * 256 + out[:, 1::2]).astype(np.float64)
    return out
args = [a for a in sys.argv[1:] if a != "--bins"]
bins = "--bins" in sys.argv[1:]
if len(args) not in (1, 2):
    sys.exit(__doc__)
run = args[0]
count = int(args[1]) if len(args) == 2 else 8
edges = [0, 5, 10, 20, 40, 80]
bin_pixels = np.zeros(len(edges) - 1); bin_error = np.zeros(len(edges) - 1)
pred = np.load(f"{run}/eval_depth/predictions.npy")
lines = [l.split(",")[0] for l in open(f"{run}/eval_depth/per_image.csv").read().splitlines()[1:]]
rs = []
for i, l in enumerate(lines[:count]):
    drive = l.split("/")[1]; fr = l.split("/")[-1]
    gt = read_png(f"{run}/world_kitti_raw/2011_09_26/{drive}/ground_truth/depth_02/{fr}") / 256.0
    H, W = gt.shape; d = pred[i]
    ys = (np.arange(H) * d.shape[0] // H); xs = (np.arange(W) * d.shape[1] // W)
    dp = d[ys][:, xs]
    m = (gt > 1e-3) & (gt < 80)
    g, q = gt[m], dp[m]
    # slope of log pred vs log gt: 1 = right range, < 1 = compressed
    A = np.vstack([np.log(g), np.ones_like(g)]).T
    k = np.linalg.lstsq(A, np.log(q), rcond=None)[0][0]
    rs.append(k)
    rel = np.abs(q * np.median(g) / np.median(q) - g) / g
    for b in range(len(edges) - 1):
        sel = (g >= edges[b]) & (g < edges[b + 1])
        bin_pixels[b] += sel.sum(); bin_error[b] += rel[sel].sum()
print("log-log slope of predicted vs true depth per image (1 = the true range, < 1 = compressed):", np.round(rs, 2), "mean", round(float(np.mean(rs)), 3))
if bins:
    for b in range(len(edges) - 1):
        print(f"{edges[b]:3d}-{edges[b+1]:3d} m: {100 * bin_pixels[b] / bin_pixels.sum():5.1f} % of pixels, abs_rel "
              f"{bin_error[b] / max(bin_pixels[b], 1):.3f}, {100 * bin_error[b] / bin_error.sum():5.1f} % of the error")
