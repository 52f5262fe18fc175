"""Cost of one training step of the default model and of the guided, lateral-scale-10 candidate on
the same batches, in one run (collate, forward, backward, optimiser step; medians over 35 batches
of 128 after 5 of warm-up), and of the two validations, with the epoch time they imply.

    .venv/bin/python experiments/guided_lateral/step_cost.py data/train_us101_b5 > results/benchmarks/guided_lateral/step_cost.txt
"""
import sys, time, statistics as st
import torch
from epgsim.data.dataset import collate_windows, open_windows, split_by_episode, decision_groups
from epgsim.predict.train import TrainConfig, build_model, batch_loss, validation_plan_effect, validation_ade

torch.set_num_threads(int(sys.argv[2]) if len(sys.argv) > 2 else 2)
data = sys.argv[1]
t = time.perf_counter(); ws = open_windows(data); print("open", len(ws), round(time.perf_counter() - t, 1), "s")
train_w, val_w = split_by_episode(ws, 0.1, 0)
g = torch.Generator().manual_seed(0)
idx = torch.randperm(len(train_w), generator=g)[:128 * 40].tolist()
batches = [[train_w[i] for i in idx[j:j + 128]] for j in range(0, len(idx), 128)]
t = time.perf_counter(); cols = [collate_windows(b) for b in batches]; tc = (time.perf_counter() - t) / len(batches)
print(f"collate {tc*1000:.1f} ms/batch")
for name, kw in (("epg_mgcn", {}), ("guided_lat10", dict(model="epg_mgcn_plan_decoder", lateral_scale=10.0))):
    model, _ = build_model(TrainConfig(**kw))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    tf, tb, ts = [], [], []
    for b in cols:
        t0 = time.perf_counter(); loss = batch_loss(model, b); t1 = time.perf_counter()
        opt.zero_grad(); loss.backward(); t2 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0); opt.step(); t3 = time.perf_counter()
        tf.append(t1 - t0); tb.append(t2 - t1); ts.append(t3 - t2)
    f, bk, s = (st.median(x[5:]) * 1000 for x in (tf, tb, ts))
    nb = len(train_w) / 128
    print(f"{name}: forward {f:.1f} backward {bk:.1f} step {s:.1f} ms; epoch estimate "
          f"{nb * (f + bk + s + tc * 1000) / 60000:.1f} min of which collate {nb * tc / 60:.1f} min")
    sub = val_w[:5000]
    t = time.perf_counter(); validation_ade(model, sub, 512); va = time.perf_counter() - t
    print(f"  validation ADE: {va:.1f} s per 5000 windows -> {va * len(val_w) / 5000:.0f} s per epoch")
    grp = decision_groups(val_w)
    t = time.perf_counter(); validation_plan_effect(model, val_w, grp[:300]); vp = time.perf_counter() - t
    print(f"  validation plan effect: {len(grp)} groups, {vp:.1f} s per 300 -> {vp * len(grp) / 300:.0f} s per epoch")
