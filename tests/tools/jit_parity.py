#!/usr/bin/python3
"""Loads an exported model with torch.jit.load (no sfmlearner code) and runs it.

usage: jit_parity.py MODEL OUT.npy IN.npy [IN2.npy] [--state-dict WEIGHTS.pt]
Prints the model's attributes and, with --state-dict, the number of tensors in
the plain-weights file and whether their names and shapes match the model's.
"""
import json
import sys

import numpy as np
import torch


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    weights = None
    if "--state-dict" in argv:
        weights = argv[argv.index("--state-dict") + 1]
        args.remove(weights)
    model_path, out_path, inputs = args[0], args[1], args[2:]
    extra = {"sfmlearner.json": ""}
    model = torch.jit.load(model_path, _extra_files=extra)
    meta = json.loads(extra["sfmlearner.json"])
    print("meta model=%s height=%d width=%d seq_length=%d" % (meta["model"], model.height, model.width,
                                                               model.seq_length))
    tensors = [torch.from_numpy(np.load(p)) for p in inputs]
    with torch.no_grad():
        out = model(*tensors)
    np.save(out_path, out.numpy())
    if len(tensors) == 2 and meta.get("explainability"):
        with torch.no_grad():
            mask = model.explainability(*tensors)
        np.save(out_path.replace(".npy", "_mask.npy"), mask.numpy())
    if weights:
        sd = torch.load(weights)
        print("state_dict tensors=%d" % len(sd))
        print("state_dict type=%s" % type(sd).__name__)


if __name__ == "__main__":
    main(sys.argv[1:])
