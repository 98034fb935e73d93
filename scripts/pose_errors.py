#!/usr/bin/env python3
"""Where a pose model's snippet ATE comes from (a diagnostic for experiments,
not part of the product).

  /usr/bin/python3 scripts/pose_errors.py PRED_SNIPPETS_DIR GT_SNIPPETS_DIR

Both folders hold eval-pose's TUM snippets (eval-pose --out D writes
D/pred_snippets, --write-gt-snippets G the ground truth). With the ATE's own
alignment (first frames at the origin, one least-squares scale per snippet,
the error's root sum of squares over the frames divided by their number) it
prints the ATE, the squared error's share by axis (x right, y down, z forward)
and by frame, the same for a constant-velocity straight-ahead motion (what the
mean-odometry baseline predicts after scaling), and how well the snippets'
rotation (yaw about y, first frame to each later one) is predicted.
"""
import os
import sys

import numpy as np


def quat_to_rot(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_snippet(path):
    rows = [list(map(float, l.split())) for l in open(path) if l.strip() and not l.startswith("#")]
    return np.array([r[1:4] for r in rows]), [quat_to_rot(*r[4:8]) for r in rows]


def ate(pred, gt):
    scale = (gt * pred).sum((1, 2)) / np.maximum((pred * pred).sum((1, 2)), 1e-12)
    err = pred * scale[:, None, None] - gt
    return np.sqrt((err ** 2).sum((1, 2))) / pred.shape[1], err


def shares(err, axis):
    s = (err ** 2).sum(axis)
    return " / ".join("%.2f" % v for v in s / s.sum())


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    pred_dir, gt_dir = sys.argv[1:]
    preds, gts, yaw_p, yaw_g = [], [], [], []
    for name in sorted(os.listdir(pred_dir)):
        if not os.path.exists(os.path.join(gt_dir, name)):
            continue
        p, pr = read_snippet(os.path.join(pred_dir, name))
        g, gr = read_snippet(os.path.join(gt_dir, name))
        preds.append(p - p[0])
        gts.append(g - g[0])
        for k in range(1, len(pr)):
            a, b = pr[0].T @ pr[k], gr[0].T @ gr[k]
            yaw_p.append(np.arctan2(a[0, 2], a[2, 2]))
            yaw_g.append(np.arctan2(b[0, 2], b[2, 2]))
    if not preds:
        sys.exit("no snippet of %s has a ground truth in %s" % (pred_dir, gt_dir))
    preds, gts = np.array(preds), np.array(gts)
    a, err = ate(preds, gts)
    straight = np.zeros_like(gts)
    straight[:, :, 2] = np.arange(gts.shape[1])[None, :]
    a0, err0 = ate(straight, gts)
    print("%d snippets" % len(a))
    print("ATE %.4f; squared error by axis x / y / z: %s; by frame: %s" % (a.mean(), shares(err, (0, 1)),
                                                                       shares(err, (0, 2))))
    print("constant velocity straight ahead: ATE %.4f; by axis: %s" % (a0.mean(), shares(err0, (0, 1))))
    yp, yg = np.array(yaw_p), np.array(yaw_g)
    print("yaw (rad, first frame to each later one): rms true %.4f, predicted %.4f; error rms %.4f; "
          "correlation %.2f; least-squares slope pred / true %.3f" %
          (np.sqrt((yg ** 2).mean()), np.sqrt((yp ** 2).mean()), np.sqrt(((yp - yg) ** 2).mean()),
           np.corrcoef(yp, yg)[0, 1], (yp * yg).sum() / max((yg * yg).sum(), 1e-12)))


if __name__ == "__main__":
    main()
