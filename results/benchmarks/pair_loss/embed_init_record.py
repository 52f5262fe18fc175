"""Embed the starting checkpoint's training record into a fine-tune trained before `epgsim
train --init` stored it (session 10: data/models/epg_mgcn_pair.pt, trained minutes before that
change), so that the shipped default tells its whole training on its own. The weights and the
fine-tune's own record are left as they are; the added record is the starting checkpoint's
metadata, read from that file.

    .venv/bin/python results/benchmarks/pair_loss/embed_init_record.py CKPT
"""

import sys

import torch

from epgsim.predict import checkpoint
from epgsim.predict.train import init_record


def main(path: str) -> None:
    model, cfg, meta = checkpoint.load(path)
    if not meta.get("init"):
        raise SystemExit(f"{path}: not a fine-tune")
    if meta.get("init_record") is not None:
        print(f"{path}: has its starting checkpoint's record already")
        return
    _, _, base = checkpoint.load(meta["init"])
    meta["init_record"] = init_record(base)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    checkpoint.save(path, model, cfg, meta)
    after, _, _ = checkpoint.load(path)
    assert all(torch.equal(before[k], v) for k, v in after.state_dict().items())


if __name__ == "__main__":
    main(sys.argv[1])
