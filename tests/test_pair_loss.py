"""The plan-effect (pair) loss: decision groups, the loss on a hand-built batch, training."""

import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch

from epgsim.data.dataset import collate_groups, decision_groups
from epgsim.data.shards import write_shard
from epgsim.errors import UserError
from epgsim.predict.base import plan_effect_loss
from epgsim.predict.train import TrainConfig, train
from tests.test_train_eval import straight_window


def twin(w, shift_m: float, agent: int = 1):
    """A branch of window ``w``: the same history, ``agent`` ``shift_m`` further along x at every
    future step, and the ego's plan shifted the same way."""
    fut = w.future.copy()
    fut[agent, :, 0] += shift_m
    fut[0, :, 0] += shift_m
    return replace(w, future=fut, ego_plan=fut[0].copy(), kind="planned", source="branch")


def test_decision_groups_pairs_windows_of_one_decision_only():
    a = straight_window([20.0, 18.0, 22.0])
    other_history = straight_window([20.0, 18.5, 22.0])  # same key, another history
    later = replace(straight_window([20.0, 18.0, 22.0]), t_s=4.0)  # another decision, alone
    elsewhere = replace(twin(a, 1.0), scene_id="s1")  # another scene
    other_agents = replace(twin(a, 0.5), ids=np.array([0, 1, 7]))  # same key and history, other agents
    other_valid = replace(twin(a, 0.5), history_valid=np.ones((3, 16), bool) & (np.arange(16) > 0))
    ws = [a, other_history, twin(a, -2.0), later, elsewhere, twin(a, 1.0), other_agents, other_valid]
    assert decision_groups(ws) == [[0, 2, 5]]
    b = collate_groups(ws, [[0, 2, 5], [0, 5]])
    assert b["ref"].tolist() == [0, 0, 0, 3, 3]
    assert b["history"].shape[0] == 5


def test_plan_effect_loss_exact():
    """One group of three windows (reference first), the ego and two agents, 2 steps. True: in
    window 1 agent 1 moves 2 m further than in the reference. Predicted: 1 m (error 1 at both
    steps); in window 2 agent 2 3 m further (truly 0: error 3). Every other point: error 0."""
    B, N, F = 3, 3, 2
    future = torch.zeros(B, N, F, 2)
    future[1, 1, :, 0] = 2.0
    pred = torch.zeros(B, N, F, 2)
    pred[1, 1, :, 0] = 1.0
    pred[2, 2, :, 1] = 3.0
    pred[1, 0] = 50.0  # the ego's row never counts (in a branch only, so that it does not cancel)
    valid = torch.ones(B, N, F, dtype=torch.bool)
    mask = torch.ones(B, N, dtype=torch.bool)
    ref = torch.tensor([0, 0, 0])
    # 8 points (windows 1-2 x agents 1-2 x 2 steps): 1 + 1 + 3 + 3 over 8
    assert float(plan_effect_loss(pred, future, valid, mask, ref, eps=0.0)) == pytest.approx(1.0)
    # agent 2's first step invalid in the reference: it drops out of both windows
    valid[0, 2, 0] = False
    assert float(plan_effect_loss(pred, future, valid, mask, ref, eps=0.0)) == pytest.approx(5 / 6)
    # a padded agent 2 in window 2 drops out too
    mask[2, 2] = False
    assert float(plan_effect_loss(pred, future, valid, mask, ref, eps=0.0)) == pytest.approx(2 / 5)
    # padding in the reference only drops the agent from its branches too
    mask = torch.ones(B, N, dtype=torch.bool)
    mask[0, 1] = False
    valid = torch.ones(B, N, F, dtype=torch.bool)
    assert float(plan_effect_loss(pred, future, valid, mask, ref, eps=0.0)) == pytest.approx(6 / 4)
    # a prediction that ignores the plan errs by the whole true effect
    assert float(plan_effect_loss(future * 0, future, torch.ones_like(valid), torch.ones_like(mask), ref,
                                  eps=0.0)) == pytest.approx(2 * 2 / 8)


def _grouped_dataset(tmp_path, groups: bool = True):
    rng = np.random.default_rng(3)
    ws = []
    for scene in range(4):
        for k in range(6):
            w = replace(straight_window(list(rng.uniform(8, 25, 3)), scene=f"s{scene}"), t_s=3.0 + k)
            ws.append(w)
            if groups:
                ws.append(twin(w, -2.0))
    write_shard(tmp_path / "g.npz", ws, {"test": True})
    return str(tmp_path / "g.npz")


@pytest.mark.slow
def test_training_with_the_pair_loss(tmp_path):
    data = _grouped_dataset(tmp_path)
    cfg = TrainConfig(hidden=8, epochs=3, batch_size=8, lr=3e-3, lr_milestones=(10,), val_fraction=0.25,
                      patience=5, threads=1, pair_loss_weight=1.0, pair_groups=4)
    meta = train(cfg, data, str(tmp_path / "a.pt"), progress=False, log=lambda _: None)
    h = meta["history"]
    assert h[-1]["train_loss"] < h[0]["train_loss"]
    # the validation twins move agent 1 by 2 m at every step and agent 2 not at all: 1 m on average
    assert all(e["val_true_plan_effect"] == pytest.approx(1.0, abs=1e-5) for e in h)
    assert all(0.0 <= e["val_plan_effect_error"] < 5.0 for e in h)
    # deterministic for a seed, pair draws included
    train(cfg, data, str(tmp_path / "b.pt"), progress=False, log=lambda _: None)
    sa = torch.load(tmp_path / "a.pt", weights_only=False)
    sb = torch.load(tmp_path / "b.pt", weights_only=False)
    for k, v in sa["state_dict"].items():
        assert torch.equal(v, sb["state_dict"][k]), k
    # without the pair loss the same data train other weights
    train(cfg.model_copy(update={"pair_loss_weight": 0.0}), data, str(tmp_path / "c.pt"), progress=False,
          log=lambda _: None)
    sc = torch.load(tmp_path / "c.pt", weights_only=False)
    assert any(not torch.equal(v, sc["state_dict"][k]) for k, v in sa["state_dict"].items())


def test_pair_loss_needs_decision_groups(tmp_path):
    data = _grouped_dataset(tmp_path, groups=False)
    cfg = TrainConfig(hidden=8, epochs=1, batch_size=8, val_fraction=0.25, threads=1, pair_loss_weight=1.0)
    with pytest.raises(UserError, match="decision groups"):
        train(cfg, data, str(tmp_path / "a.pt"), progress=False, log=lambda _: None)


def test_eval_reports_the_offline_plan_effect():
    """`epgsim eval`'s plan_effect: agent 2 (behind the ego, x = -12 m) moves 2 m in the branch,
    agent 1 (ahead) not at all. CV ignores the plan: share 1; the truth: 0; a predictor of half
    the effect: 0.5."""
    from epgsim.predict.evaluation import cv_predictor, evaluate, format_table

    a = straight_window([20.0, 18.0, 22.0])
    ws = [a, twin(a, -2.0, agent=2), straight_window([15.0, 14.0, 16.0])]

    def half(b):  # the truth, but only half of the branch's effect (the branch follows its reference)
        out = b["future"].copy()
        branch = np.flatnonzero(b["kind"] == 1)
        out[branch] = (b["future"][branch] + b["future"][branch - 1]) / 2
        return out

    r = evaluate({"cv": cv_predictor(), "truth": lambda b: b["future"], "half": half}, ws)
    assert r["decision_groups"] == 1
    cv, truth, h = (r["models"][k]["plan_effect"] for k in ("cv", "truth", "half"))
    assert cv["behind"]["true_m"] == pytest.approx(2.0) and cv["behind"]["points"] == 25
    assert cv["all"]["true_m"] == pytest.approx(1.0) and cv["all"]["points"] == 50
    assert cv["behind"]["share"] == pytest.approx(1.0, abs=1e-5) and cv["all"]["share"] == pytest.approx(1.0, abs=1e-5)
    assert truth["behind"]["share"] == 0.0 and truth["all"]["error_m"] == 0.0
    assert h["behind"]["share"] == pytest.approx(0.5) and h["behind"]["error_m"] == pytest.approx(1.0)
    assert "1 decisions" in format_table(r)
    assert "decision_groups" not in evaluate({"cv": cv_predictor()}, ws[2:])


@pytest.mark.slow
def test_pair_data_draws_the_groups_from_another_dataset(tmp_path):
    """``pair_data``: the ADE loss on the training data, the pair loss on another set's groups."""
    (tmp_path / "plain").mkdir()
    (tmp_path / "grouped").mkdir()
    plain = _grouped_dataset(tmp_path / "plain", groups=False)
    grouped = _grouped_dataset(tmp_path / "grouped")
    cfg = TrainConfig(hidden=8, epochs=2, batch_size=8, lr=3e-3, lr_milestones=(10,), val_fraction=0.25,
                      patience=5, threads=1, pair_loss_weight=1.0, pair_groups=4)
    quiet = dict(progress=False, log=lambda _: None)
    meta = train(cfg.model_copy(update={"pair_data": grouped}), plain, str(tmp_path / "a.pt"), **quiet)
    assert meta["data"]["path"] == plain and meta["pair_data"]["path"] == grouped and meta["pair_data"]["content_hash"]
    # the validation plan effect is the pair data's: its twins move agent 1 by 2 m, 1 m on average
    assert all(e["val_true_plan_effect"] == pytest.approx(1.0, abs=1e-5) for e in meta["history"])
    # the training data as its own pair data: the same weights as without the setting
    train(cfg.model_copy(update={"pair_data": grouped}), grouped, str(tmp_path / "b.pt"), **quiet)
    train(cfg, grouped, str(tmp_path / "c.pt"), **quiet)
    sb = torch.load(tmp_path / "b.pt", weights_only=False)["state_dict"]
    sc = torch.load(tmp_path / "c.pt", weights_only=False)["state_dict"]
    assert all(torch.equal(v, sc[k]) for k, v in sb.items())
    with pytest.raises(UserError, match="pair_data: needs pair_loss_weight"):
        train(cfg.model_copy(update={"pair_data": grouped, "pair_loss_weight": 0.0}), plain, str(tmp_path / "d.pt"), **quiet)
    with pytest.raises(UserError, match="decision groups"):
        train(cfg.model_copy(update={"pair_data": plain}), grouped, str(tmp_path / "e.pt"), **quiet)
    # resume checks the pair data by content: the same path with other windows is refused
    (tmp_path / "moved").mkdir()
    copy = str(tmp_path / "moved" / "g.npz")
    shutil.copy(grouped, copy)
    one = cfg.model_copy(update={"pair_data": copy, "epochs": 1})
    train(one, plain, str(tmp_path / "f.pt"), **quiet)
    train(one.model_copy(update={"epochs": 2}), plain, str(tmp_path / "f.pt"), resume=True, **quiet)  # unchanged: fine
    shutil.copy(plain, copy)  # now without groups, at the same path
    with pytest.raises(UserError, match="pair_data: .* other windows"):
        train(one.model_copy(update={"epochs": 3}), plain, str(tmp_path / "f.pt"), resume=True, **quiet)
