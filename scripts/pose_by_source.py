#!/usr/bin/env python3
"""Per-source agreement of predicted and true snippet motion (a diagnostic for
experiments, not part of the product).

  /usr/bin/python3 scripts/pose_by_source.py PRED_SNIPPETS_DIR GT_SNIPPETS_DIR

Both folders hold eval-pose's TUM snippets (eval-pose --out-dir D writes
D/pred_snippets, --write-gt-snippets G the ground truth). For every source
frame it prints the median ratio |t_pred| / |t_true| (network units per metre)
and the median cosine between the two, each position taken in the target's
(middle frame's) coordinates, over snippets that move more than 0.1 m.
"""
import os
import sys

import numpy as np


def quat_to_rot(qx, qy, qz, qw):
    x, y, z, w = qx, qy, qz, qw
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_snippet(path):
    rows = [list(map(float, l.split())) for l in open(path) if l.strip() and not l.startswith("#")]
    return [(np.array(r[1:4]), quat_to_rot(*r[4:8])) for r in rows]


def relative_to_target(snippet):
    c = len(snippet) // 2
    tc, Rc = snippet[c]
    return [Rc.T @ (t - tc) for t, _ in snippet]


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    pred_dir, gt_dir = sys.argv[1:]
    names = sorted(n for n in os.listdir(pred_dir) if n.endswith(".txt"))
    ratios, cosines = {}, {}
    for n in names:
        p = relative_to_target(read_snippet(os.path.join(pred_dir, n)))
        g = relative_to_target(read_snippet(os.path.join(gt_dir, n)))
        c = len(p) // 2
        if max(np.linalg.norm(v) for v in g) < 0.1:
            continue
        for i in range(len(p)):
            if i == c or np.linalg.norm(g[i]) < 1e-6:
                continue
            ratios.setdefault(i - c, []).append(np.linalg.norm(p[i]) / np.linalg.norm(g[i]))
            cosines.setdefault(i - c, []).append(p[i] @ g[i] / (np.linalg.norm(p[i]) * np.linalg.norm(g[i]) + 1e-12))
    print("| source | median |t| pred / true (units per m) | median cosine | snippets |")
    print("|---|---|---|---|")
    for k in sorted(ratios):
        print(f"| t{k:+d} | {np.median(ratios[k]):.4f} | {np.median(cosines[k]):.3f} | {len(ratios[k])} |")


if __name__ == "__main__":
    main()
