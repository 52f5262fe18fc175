"""The plan effect in a training set's decision groups (`dataset.decision_groups`: the main
line's window and its counterfactual branches), broken down as `breakdown.py` breaks down the
closed loop's: per branch, its ego future's kind (a lane change left / right: the final lateral
offset beyond half a lane; else slower / faster / alike than the main line by 5 m at the end),
and per neighbour behind the ego its lane relative to the ego's at the decision. True effect
``future_i - future_ref`` against a checkpoint's predicted one; gain = sum dp.dt / sum dt.dt.

    .venv/bin/python experiments/plan_effect_breakdown/data_breakdown.py data/train_us101_lib 10 default > results/benchmarks/plan_effect_breakdown/data_breakdown.txt
"""

import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from epgsim.data.dataset import decision_groups, open_windows
from epgsim.predict import checkpoint as ck
from epgsim.predict.base import TorchPredictor, collate
from epgsim.predict.train import subsample_episodes

sys.path.insert(0, str(Path(__file__).parent))
from breakdown import place  # noqa: E402 - the same labels as the closed loop's breakdown

HALF_LANE_M = 1.85


def plan_kind(plan: np.ndarray, ref_plan: np.ndarray) -> str:
    if plan[-1, 1] > HALF_LANE_M:
        return "change_left"
    if plan[-1, 1] < -HALF_LANE_M:
        return "change_right"
    dx = plan[-1, 0] - ref_plan[-1, 0]
    return "slower" if dx < -5 else "faster" if dx > 5 else "alike"


def main(data: str, episodes: int, checkpoint: str) -> None:
    torch.set_num_threads(2)
    windows = subsample_episodes(open_windows(data), episodes, 0)
    groups = decision_groups(windows)
    pred = TorchPredictor(ck.load(ck.resolve(checkpoint))[0])
    rows = defaultdict(lambda: [[], []])
    for g in groups:
        ws = [windows[i] for i in g]
        b = collate(ws)
        plans = np.stack([w.future[0] for w in ws])[None]  # every member's ego future, one batch
        b1 = {k: v[:1] for k, v in b.items()}
        p = pred.predict_batch(b1, plans)[0]  # (K, N, F, 2): the shared history, each future
        ref = ws[0]
        n = ref.history.shape[0]
        lane_rel = ref.lane.astype(int) - int(ref.lane[0])
        for i, w in enumerate(ws[1:], 1):
            kind = plan_kind(w.future[0], ref.future[0])
            both = w.future_valid & ref.future_valid
            both[0] = False
            dt = w.future - ref.future
            dp = p[i, :n] - p[0, :n]
            for j in range(1, n):
                if not both[j].any() or ref.history[j, -1, 0] >= 0:
                    continue
                for key in (f"{place(lane_rel[j], ref.history[j, -1, 0])} {kind}", f"behind {kind}", "behind"):
                    rows[key][0].append(dp[j][both[j]])
                    rows[key][1].append(dt[j][both[j]])
    print(f"{data}: {episodes} episodes, {len(groups)} decision groups; {checkpoint}")
    print("key points err true share pred_size gain")
    for key in sorted(rows):
        dp, dt = np.concatenate(rows[key][0]), np.concatenate(rows[key][1])
        err = np.linalg.norm(dp - dt, axis=-1).mean()
        true = np.linalg.norm(dt, axis=-1).mean()
        gain = (dp * dt).sum() / max((dt * dt).sum(), 1e-12)
        print(f"{key.replace(' ', '_')} {len(dp)} {err:.3f} {true:.3f} {err / max(true, 1e-12):.3f} "
              f"{np.linalg.norm(dp, axis=-1).mean():.3f} {gain:.3f}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
