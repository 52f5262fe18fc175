"""EPG-MGCN, the baselines, the Predictor wrappers, the loss and checkpoints (epgsim.predict)."""

import copy
import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from epgsim.predict import checkpoint
from epgsim.predict.base import (
    ConstantVelocityPredictor,
    Predictor,
    TorchPredictor,
    collate,
    displacement_loss,
    masked_ade,
    masked_fde,
    to_torch,
)
from epgsim.predict.baselines import VLSTM, VLSTMConfig, constant_velocity_kalman
from epgsim.predict.model import ABLATION_ROWS, EPGMGCN, ModelConfig

DT = 0.2
T_HIST = (np.arange(16) - 15) * DT  # -3 s .. 0
T_FUT = np.arange(1, 26) * DT


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    # tiny tensors: a second intra-op thread only adds synchronisation, and on a shared
    # machine a descheduled worker thread makes timings erratic
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def scene(n=5, seed=0, categories=None):
    """A highway window: ego at the origin driving +x at 25 m/s, others in 3 lanes within 20 m."""
    rng = np.random.default_rng(seed)
    x0 = np.concatenate([[0.0], rng.uniform(-20, 20, n - 1)])
    y0 = np.concatenate([[0.0], 3.7 * rng.integers(-1, 2, n - 1)])
    vx = np.concatenate([[25.0], rng.uniform(20, 30, n - 1)])
    vy = np.concatenate([[0.0], rng.normal(0, 0.3, n - 1)])
    hist = np.stack([x0[:, None] + vx[:, None] * T_HIST, y0[:, None] + vy[:, None] * T_HIST], -1)
    fut = np.stack([x0[:, None] + vx[:, None] * T_FUT, y0[:, None] + vy[:, None] * T_FUT], -1)
    cat = rng.integers(0, 3, n) if categories is None else np.asarray(categories)
    return dict(history=hist, history_valid=np.ones((n, 16), bool), category=cat,
                ego_plan=fut[0], future=fut, future_valid=np.ones((n, 25), bool))


def plan(speed=25.0, lateral=0.0):
    return np.stack([speed * T_FUT, lateral * np.clip(T_FUT / 3.0, 0, 1)], -1)


# the last plan nearly stops: its final point (10, 0) is behind the agents ahead of x = 10 m,
# so the planning graph differs between plans
PLANS = np.stack([plan(25), plan(15), plan(25, 3.7), plan(32, -3.7), plan(2)])
#: float32 agreement of two evaluations of the same maths in differently shaped batches
F32 = dict(atol=1e-5, rtol=1e-6)


def run(model, batch, plans):
    t = to_torch({k: batch[k] for k in ("history", "history_valid", "category", "agent_mask")})
    with torch.no_grad():
        return model(t["history"], t["history_valid"], t["category"], t["agent_mask"],
                     torch.tensor(plans, dtype=torch.float32))


def model_for(config, seed=0):
    torch.manual_seed(seed)
    m = EPGMGCN(config).eval()
    with torch.no_grad():  # a stronger head than the near-CV initialisation, for visible effects
        for dec in m.decoders.members:
            dec.head.weight.normal_(0, 0.5)
    return m


# -- config -----------------------------------------------------------------------------------

def test_ablation_rows_and_no_plan():
    flags = ("use_distance", "use_visibility", "use_planning", "use_category", "use_plan_guidance",
             "use_category_decoders")
    table = {  # the paper's Table II
        "A1": (1, 0, 0, 0, 0, 0), "A2": (1, 1, 0, 0, 0, 0), "A3": (1, 1, 1, 0, 0, 0),
        "A4": (1, 1, 1, 1, 0, 0), "A5": (1, 1, 1, 1, 1, 0), "A6": (1, 1, 1, 1, 1, 1),
    }
    assert set(ABLATION_ROWS) == set(table)
    for row, expected in table.items():
        cfg = ModelConfig.ablation(row, hidden=16)
        assert tuple(int(getattr(cfg, f)) for f in flags) == expected, row
        assert cfg.hidden == 16
    assert ModelConfig.ablation("A6", hidden=16) == ModelConfig(hidden=16)
    np_cfg = ModelConfig.no_plan()
    assert not np_cfg.use_planning and not np_cfg.use_plan_guidance and not np_cfg.plan_dependent
    assert np_cfg.use_category and np_cfg.use_category_decoders
    with pytest.raises(ValueError):
        ModelConfig.ablation("A7")
    with pytest.raises(ValueError):
        ModelConfig(use_distance=False, use_visibility=False, use_planning=False, use_category=False)
    with pytest.raises(ValueError):
        ModelConfig.from_dict({**ModelConfig().to_dict(), "hidden_size": 3})
    assert ModelConfig.from_dict(ModelConfig(hidden=8).to_dict()) == ModelConfig(hidden=8)
    assert len(EPGMGCN(ModelConfig.ablation("A5", hidden=8)).decoders) == 1
    assert len(EPGMGCN(ModelConfig(hidden=8)).decoders) == 3


# -- the network ------------------------------------------------------------------------------

def test_shapes_and_ego_row_is_the_plan():
    m = model_for(ModelConfig(hidden=16))
    batch = collate([scene(5, 0), scene(3, 1)])
    plans = np.stack([PLANS, PLANS[::-1]])
    out = run(m, batch, plans)
    assert out.shape == (2, 5, 5, 25, 2)
    np.testing.assert_allclose(out[:, :, 0].numpy(), plans, atol=1e-5)
    assert torch.all(out[1, :, 3:] == 0)  # padded rows
    single = run(m, batch, plans[:, 0])
    assert single.shape == (2, 5, 25, 2)


def test_planning_graph_only_config_and_bad_category():
    cfg = ModelConfig(hidden=8, use_distance=False, use_visibility=False, use_category=False)
    out = run(model_for(cfg), collate([scene(4, 1)]), PLANS[None])
    assert out.shape == (1, 5, 4, 25, 2) and torch.isfinite(out).all()
    w = scene(4, 1, categories=[0, 1, 3, 0])  # 3 is no category
    with pytest.raises(ValueError, match="category"):
        run(model_for(ModelConfig(hidden=8)), collate([w]), PLANS[None])
    run(model_for(ModelConfig.ablation("A5", hidden=8)), collate([w]), PLANS[None])  # one decoder


@pytest.mark.parametrize("config", [ModelConfig(hidden=16), ModelConfig.ablation("A1", hidden=16)])
def test_padded_agents_change_nothing(config):
    m = model_for(config)
    real = scene(5, 2)
    ref = run(m, collate([real]), PLANS[None])
    # three padding rows with garbage histories right next to the real agents, valid=True,
    # categories in and out of range: masked out, they must not matter
    padded = collate([real, scene(8, 5)])
    padded = {k: v[:1].copy() for k, v in padded.items()}
    rng = np.random.default_rng(9)
    padded["history"][0, 5:] = rng.normal(0, 3, (3, 16, 2))
    padded["history_valid"][0, 5:] = True
    padded["category"][0, 5:] = [1, 2, 7]
    assert not padded["agent_mask"][0, 5:].any()
    out = run(m, padded, PLANS[None])
    np.testing.assert_allclose(out[0, :, :5].numpy(), ref[0].numpy(), **F32)
    assert torch.all(out[0, :, 5:] == 0)
    # the same garbage as REAL agents does change the others (so the check above can fail)
    unmasked = {**padded, "agent_mask": np.ones_like(padded["agent_mask"]),
                "category": np.array([[*padded["category"][0, :5], 1, 2, 0]])}
    changed = run(m, unmasked, PLANS[None])
    assert (changed[0, :, 1:5] - ref[0, :, 1:5]).abs().max() > 1e-4


def test_batch_of_windows_equals_single_windows():
    m = model_for(ModelConfig(hidden=16))
    windows = [scene(6, 3), scene(4, 4), scene(2, 5)]
    plans = np.stack([PLANS] * 3)
    out = run(m, collate(windows), plans)
    for i, w in enumerate(windows):
        one = run(m, collate([w]), plans[i:i + 1])
        n = w["history"].shape[0]
        np.testing.assert_allclose(out[i, :, :n].numpy(), one[0].numpy(), **F32)


def _plan_effect(config):
    m = model_for(config)
    out = run(m, collate([scene(6, 6)]), PLANS[None])[0]  # (K, N, F, 2)
    return (out[1:, 1:] - out[:1, 1:]).abs().max().item()


def test_ego_plan_changes_predictions_only_when_the_plan_is_used():
    assert _plan_effect(ModelConfig(hidden=16)) > 1e-3
    assert _plan_effect(ModelConfig.ablation("A3", hidden=16)) > 1e-4  # G^P alone
    assert _plan_effect(ModelConfig(hidden=16, use_planning=False)) > 1e-3  # PGP alone
    assert _plan_effect(ModelConfig.no_plan(hidden=16)) == 0.0
    assert _plan_effect(ModelConfig.ablation("A2", hidden=16)) == 0.0
    # epgsim's plan-reading decoders alone (no G^P, no PGP) make the plan matter too
    only_decoder = ModelConfig(hidden=16, use_planning=False, use_plan_guidance=False, use_plan_decoder=True)
    assert only_decoder.plan_dependent and _plan_effect(only_decoder) > 1e-3
    assert not ModelConfig.no_plan(hidden=16, use_plan_decoder=True).use_plan_decoder


def test_plan_kind_is_read_only_by_a_model_that_uses_it():
    """`ModelConfig.use_plan_kind`: the plan's kind (1 counterfactual, 0 the ego's recorded
    future) changes the neighbours' predictions, not the ego row; None means 1, per window of a
    batch; a model without the flag ignores the keyword's absence and needs no kind."""
    batch = collate([scene(6, 6), scene(4, 7)])
    t = to_torch({k: batch[k] for k in ("history", "history_valid", "category", "agent_mask")})
    args = (t["history"], t["history_valid"], t["category"], t["agent_mask"],
            torch.tensor(np.stack([PLANS, PLANS]), dtype=torch.float32))
    m = model_for(ModelConfig(hidden=16, use_plan_kind=True))
    assert m.plan_encoder.conv.in_channels == 3
    with torch.no_grad():
        cf, rec, default = m(*args, plan_kind=torch.ones(2)), m(*args, plan_kind=torch.zeros(2)), m(*args)
        mixed = m(*args, plan_kind=torch.tensor([0.0, 1.0]))
    assert torch.equal(default, cf)
    assert (cf[:, :, 1:] - rec[:, :, 1:]).abs().max().item() > 1e-3
    assert torch.equal(cf[:, :, 0], rec[:, :, 0])  # the ego row is the plan either way
    np.testing.assert_allclose(mixed[0].numpy(), rec[0].numpy(), **F32)
    np.testing.assert_allclose(mixed[1].numpy(), cf[1].numpy(), **F32)
    with pytest.raises(ValueError, match="plan_kind must be"):
        m(*args, plan_kind=torch.ones(3))
    plain = model_for(ModelConfig(hidden=16))
    assert plain.plan_encoder.conv.in_channels == 2
    with pytest.raises(ValueError, match="use_plan_kind needs use_plan_guidance"):
        ModelConfig(hidden=16, use_plan_guidance=False, use_plan_kind=True)
    assert not ModelConfig.no_plan(hidden=16, use_plan_kind=True).use_plan_kind


def test_planning_graph_branch_sees_only_the_final_point_direction():
    # two plans with the same final point but different speed profiles: with G^P as the only
    # plan input the predictions are identical (the graph depends on the final point only)
    m = model_for(ModelConfig.ablation("A3", hidden=16))
    p1 = plan(25)
    p2 = p1.copy()
    p2[:-1] *= 0.5
    out = run(m, collate([scene(6, 6)]), np.stack([p1, p2])[None])[0]
    assert torch.equal(out[0, 1:], out[1, 1:])


def test_each_category_has_its_own_decoder(monkeypatch):
    cats = [0, 0, 1, 2, 1, 0, 2]
    w = collate([scene(7, 7, categories=cats)])
    m = model_for(ModelConfig(hidden=16))
    ref = run(m, w, PLANS[None])[0]
    for g in range(3):
        m2 = copy.deepcopy(m)
        with torch.no_grad():
            for p in m2.decoders[g].parameters():
                p.add_(0.05 * torch.randn_like(p))
        out = run(m2, w, PLANS[None])[0]
        for i, c in enumerate(cats):
            if i == 0:
                continue
            same = torch.equal(out[:, i], ref[:, i])
            assert same == (c != g), (g, i, c)
    # the grouped rollout equals each decoder module run on its own rows
    rows, p0, v0 = torch.randn(9, 16, 16), torch.randn(9, 2) * 10, torch.randn(9, 2) * 10
    group = torch.tensor([0, 2, -1, 1, 0, 2, 2, -1, 0])
    with torch.no_grad():
        out = m.decoders(rows, p0, v0, group)
        for g in range(3):
            idx = (group == g).nonzero()[:, 0]
            np.testing.assert_allclose(out[idx].numpy(), m.decoders[g](rows[idx], p0[idx], v0[idx]).numpy(),
                                       atol=1e-4, rtol=1e-5)
        assert torch.all(out[group == -1] == 0)
    # the same with plan-reading decoders (each row gets its own plan), and with the lateral
    # inputs scaled (`ModelConfig.lateral_scale`: folded into the grouped step's weights)
    guide = torch.randn(9, 25, 2) * 20
    for cfg in (ModelConfig(hidden=16, use_plan_decoder=True),
                ModelConfig(hidden=16, use_plan_decoder=True, lateral_scale=10.0)):
        mg = model_for(cfg)
        with torch.no_grad():
            out = mg.decoders(rows, p0, v0, group, guide)
            for g in range(3):
                idx = (group == g).nonzero()[:, 0]
                np.testing.assert_allclose(out[idx].numpy(),
                                           mg.decoders[g](rows[idx], p0[idx], v0[idx], guide[idx]).numpy(),
                                           atol=1e-4, rtol=1e-5)
    # rows cut into chunks of 2 (each category over several chunks, its last one padded) give
    # the same rollout as one chunk per category
    with torch.no_grad():
        whole = mg.decoders(rows, p0, v0, group, guide)
        monkeypatch.setattr(type(mg.decoders), "MIN_CHUNK_ROWS", 2)
        chunked = mg.decoders(rows, p0, v0, group, guide)
    np.testing.assert_allclose(chunked.numpy(), whole.numpy(), atol=1e-4, rtol=1e-5)
    assert torch.all(chunked[group == -1] == 0)
    # and the same gradients
    grads = []
    for size in (8, 2):
        monkeypatch.setattr(type(mg.decoders), "MIN_CHUNK_ROWS", size)
        mg.zero_grad()
        r = rows.clone().requires_grad_(True)
        mg.decoders(r, p0, v0, group, guide).sum().backward()
        grads.append([r.grad.clone()] + [q.grad.clone() for q in mg.decoders.parameters()])
    for a, b in zip(*grads):
        np.testing.assert_allclose(b.numpy(), a.numpy(), atol=1e-4 * float(a.abs().max()), rtol=1e-4)


def test_k_plans_in_one_batch_equal_k_single_forwards():
    batch = collate([scene(6, 8), scene(4, 9)])
    plans = np.stack([PLANS, PLANS[[2, 0, 4, 3, 1]]])
    for config in (ModelConfig(hidden=16), ModelConfig.no_plan(hidden=16),
                   ModelConfig.ablation("A3", hidden=16), ModelConfig(hidden=16, use_plan_decoder=True)):
        m = model_for(config)
        out = run(m, batch, plans)
        for k in range(plans.shape[1]):
            np.testing.assert_allclose(out[:, k].numpy(), run(m, batch, plans[:, k]).numpy(), **F32)
        # in float64 the agreement is to rounding
        m64 = copy.deepcopy(m).double()
        t = {k: (v.double() if v.is_floating_point() else v) for k, v in to_torch(batch).items()}
        p64 = torch.tensor(plans, dtype=torch.float64)
        with torch.no_grad():
            args = (t["history"], t["history_valid"], t["category"], t["agent_mask"])
            out64 = m64(*args, p64)
            for k in range(plans.shape[1]):
                np.testing.assert_allclose(out64[:, k].numpy(), m64(*args, p64[:, k]).numpy(),
                                           atol=1e-9, rtol=0)


def test_plan_independent_parts_run_once_for_k_plans():
    m = model_for(ModelConfig(hidden=16))
    calls = {}
    for name in ("distance", "visibility", "category", "planning"):
        m.branches[name][0].register_forward_hook(
            lambda mod, inp, out, name=name: calls.__setitem__(name, calls.get(name, 0) + 1))
    out = run(m, collate([scene(5, 1)]), PLANS[None])
    assert out.shape[1] == 5
    assert calls == {"distance": 1, "visibility": 1, "category": 1, "planning": 1}


@pytest.mark.slow
def test_training_lowers_the_loss():
    # agents accelerate by category (cars +1.5, trucks -1.5 m/s^2, motorcycles drift left):
    # constant velocity, the untrained network's prior, is wrong in a learnable way
    torch.manual_seed(0)
    windows = []
    for s in range(12):
        w = scene(4, 100 + s)
        acc = np.array([[1.5, 0.0], [-1.5, 0.0], [0.0, 0.6]])[w["category"]]
        acc[0] = 0
        w["future"] = w["future"] + 0.5 * acc[:, None, :] * T_FUT[None, :, None] ** 2
        windows.append(w)
    batch = to_torch(collate(windows))
    m = EPGMGCN(ModelConfig(hidden=16, n_blocks=1))
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)

    def loss_now():
        pred = m(batch["history"], batch["history_valid"], batch["category"], batch["agent_mask"],
                 batch["ego_plan"])
        return displacement_loss(pred, batch["future"], batch["future_valid"], batch["agent_mask"])

    with torch.no_grad():
        before = loss_now().item()
    for _ in range(40):
        opt.zero_grad()
        loss = loss_now()
        loss.backward()
        opt.step()
    with torch.no_grad():
        after = loss_now().item()
    assert after < 0.6 * before, (before, after)


# -- predictors and metrics -------------------------------------------------------------------

def test_torch_predictor_numpy_in_out():
    m = model_for(ModelConfig(hidden=16))
    w = scene(5, 11)
    p = TorchPredictor(m)
    assert isinstance(p, Predictor)
    out = p.predict(w, PLANS)
    assert out.shape == (5, 5, 25, 2) and out.dtype == np.float64
    np.testing.assert_allclose(out, run(m, collate([w]), PLANS[None])[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(out[:, 0], PLANS, atol=1e-5)
    obj = SimpleNamespace(**w)  # attribute access (a Window) works too
    np.testing.assert_allclose(p.predict(obj, PLANS[0])[0], out[0], **F32)
    with pytest.raises(ValueError):
        p.predict(w, np.zeros((4, 20, 2)))
    # a window may carry its own agent mask: masked agents are ignored and come out as zeros
    masked = {**w, "agent_mask": np.array([1, 1, 0, 1, 1], bool)}
    got = p.predict(masked, PLANS)
    assert np.all(got[:, 2] == 0)
    keep = [0, 1, 3, 4]
    sub = {k: (v[keep] if k in ("history", "history_valid", "category") else v) for k, v in w.items()}
    np.testing.assert_allclose(got[:, keep], p.predict(sub, PLANS), **F32)


def test_constant_velocity_is_exact_on_straight_constant_speed_history():
    w = scene(4, 12)
    w["history_valid"][2, :5] = False  # appears late
    w["history_valid"][3, [3, 8, 9]] = False  # gaps
    cv = constant_velocity_kalman(w["history"], w["history_valid"])
    np.testing.assert_allclose(cv, w["future"], atol=1e-9, rtol=0)
    pred = ConstantVelocityPredictor().predict(w, PLANS)
    assert isinstance(ConstantVelocityPredictor(), Predictor)
    assert pred.shape == (5, 4, 25, 2)
    np.testing.assert_array_equal(pred[:, 0], PLANS)
    assert masked_ade(pred, w["future"], w["future_valid"]) < 1e-9
    # batched shapes, an agent seen once stays put, a never-seen one stays at the origin
    valid = np.ones((2, 3, 16), bool)
    valid[0, 1] = False
    valid[0, 1, 7] = True
    valid[1, 2] = False
    hist = np.stack([w["history"][:3]] * 2)
    out = constant_velocity_kalman(hist, valid)
    assert out.shape == (2, 3, 25, 2)
    np.testing.assert_array_equal(out[0, 1], np.repeat(hist[0, 1, 7][None], 25, 0))
    np.testing.assert_array_equal(out[1, 2], 0.0)


def test_constant_velocity_filters_noise():
    rng = np.random.default_rng(0)
    truth = np.stack([20.0 * T_HIST, np.zeros(16)], -1)[None]
    noisy = truth + rng.normal(0, 0.3, truth.shape)
    fut = np.stack([20.0 * T_FUT, np.zeros(25)], -1)[None]
    kf = constant_velocity_kalman(noisy, np.ones((1, 16), bool))
    naive = noisy[:, -1:] + (noisy[:, -1:] - noisy[:, -2:-1]) * np.arange(1, 26)[None, :, None]
    assert np.abs(kf - fut).max() < 0.5 * np.abs(naive - fut).max()


def test_vlstm_same_signature_and_conventions():
    torch.manual_seed(0)
    m = VLSTM(VLSTMConfig(hidden=16)).eval()
    real = collate([scene(4, 13)])
    padded = collate([scene(4, 13), scene(6, 14)])
    padded = {k: v[:1] for k, v in padded.items()}
    out = run(m, real, PLANS[None])
    assert out.shape == (1, 5, 4, 25, 2)
    np.testing.assert_allclose(out[0, :, 0].numpy(), PLANS, atol=1e-5)
    assert torch.equal(out[0, 0, 1:], out[0, 2, 1:])  # the plan is ignored
    np.testing.assert_allclose(run(m, padded, PLANS[None])[0, :, :4].numpy(), out[0].numpy(), atol=1e-5)
    assert TorchPredictor(m).predict(scene(4, 13), PLANS).shape == (5, 4, 25, 2)


def test_loss_and_metrics_exact():
    fut = np.zeros((3, 25, 2))
    pred = np.zeros((3, 25, 2))
    pred[1, :, 0] = 3.0
    pred[1, :, 1] = 4.0  # agent 1: 5 m everywhere
    pred[2, :, 0] = 1.0  # agent 2: 1 m everywhere ...
    pred[2, -1, 0] = 11.0  # ... and 11 m at the end
    pred[0] = 100.0  # the ego: excluded
    valid = np.ones((3, 25), bool)
    assert masked_ade(pred, fut, valid) == pytest.approx((25 * 5 + 24 * 1 + 11) / 50)
    assert masked_fde(pred, fut, valid) == pytest.approx((5 + 11) / 2)
    assert masked_fde(pred, fut, valid, step=4) == pytest.approx(3.0)
    valid[2, -1] = False
    mask = np.array([True, True, True])
    assert masked_fde(pred, fut, valid, mask) == pytest.approx(5.0)
    assert masked_ade(pred, fut, valid, np.array([True, False, True])) == pytest.approx(1.0)
    assert np.isnan(masked_ade(pred, fut, np.zeros_like(valid)))
    loss = displacement_loss(torch.tensor(pred), torch.tensor(fut), torch.tensor(valid),
                             torch.tensor(mask), eps=0.0)
    assert loss.item() == pytest.approx((25 * 5 + 24 * 1) / 49)
    k_pred = np.stack([pred, pred])  # (K, N, F, 2) against one future
    assert masked_ade(k_pred, fut, valid) == pytest.approx((25 * 5 + 24 * 1) / 49)


# -- checkpoints ------------------------------------------------------------------------------

def test_checkpoint_round_trip_identical_predictions(tmp_path):
    for model in (model_for(ModelConfig.ablation("A4", hidden=8)), VLSTM(VLSTMConfig(hidden=8))):
        path = tmp_path / f"{type(model).__name__}.pt"
        extra = {"epochs": 3, "val_ade_m": 1.25, "data": ["a", "b"], "note": None}
        checkpoint.save(path, model, model.config, extra)
        loaded, config, got_extra = checkpoint.load(path)
        assert type(loaded) is type(model) and config == model.config and got_extra == extra
        assert not loaded.training
        w = collate([scene(5, 15)])
        assert torch.equal(run(loaded, w, PLANS[None]), run(model.eval(), w, PLANS[None]))


def test_checkpoint_errors_name_the_file(tmp_path):
    model = model_for(ModelConfig(hidden=8))
    good = tmp_path / "good.pt"
    checkpoint.save(good, model, model.config)
    data = good.read_bytes()

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a checkpoint")
    for bad in (truncated, garbage, tmp_path / "missing.pt"):
        with pytest.raises(checkpoint.CheckpointError, match=str(bad)):
            checkpoint.load(bad)

    payload = torch.load(good, weights_only=True)
    cases = {
        "version": {**payload, "format_version": 99},
        "format": {**payload, "format": "something-else"},
        "config": {**payload, "config": {**payload["config"], "hidden": 16}},  # weights are for 8
        "keys": {**payload, "config": {**payload["config"], "use_category_decoders": False}},
        "class": {**payload, "model_class": "Transformer"},
    }
    for name, p in cases.items():
        path = tmp_path / f"{name}.pt"
        torch.save(p, path)
        with pytest.raises(checkpoint.CheckpointError, match=str(path)) as info:
            checkpoint.load(path)
        assert info.value.path == str(path)
    with pytest.raises(ValueError):
        checkpoint.save(tmp_path / "x.pt", model, ModelConfig(hidden=16))
    with pytest.raises(TypeError):
        checkpoint.save(tmp_path / "x.pt", model, model.config, {"bad": object()})



@pytest.mark.parametrize("target", [ModelConfig(hidden=16, use_plan_decoder=True),
                                    ModelConfig(hidden=16, lateral_scale=10.0),
                                    ModelConfig(hidden=16, use_plan_decoder=True, lateral_scale=10.0)])
def test_warm_start_keeps_the_predictions(target):
    """`warm_start`: the guided decoder's zero columns and the lateral inputs' rescaled weights
    leave every prediction as it was, for every plan; the change reaches the model once the
    weights move; any other pair of configs is refused."""
    from epgsim.predict.model import warm_start

    base_cfg = ModelConfig(hidden=16)
    base = model_for(base_cfg).eval()
    twin = EPGMGCN(target).eval()
    twin.load_state_dict(warm_start(base.state_dict(), base_cfg, target))
    batch = collate([scene(6, 8), scene(4, 9)])
    plans = np.stack([PLANS, PLANS[[2, 0, 4, 3, 1]]])
    # equal to float32 rounding (positions of ~70 m: a few 1e-5 m)
    np.testing.assert_allclose(run(twin, batch, plans).numpy(), run(base, batch, plans).numpy(), atol=1e-5, rtol=1e-6)
    # without the compensation the lateral scale changes the predictions (the test can fail)
    if target.lateral_scale != 1.0:
        raw = EPGMGCN(dataclasses.replace(target, use_plan_decoder=False)).eval()
        raw.load_state_dict(base.state_dict())
        assert np.abs(run(raw, batch, plans).numpy() - run(base, batch, plans).numpy()).max() > 1e-3
    with torch.no_grad():
        for m in twin.decoders.members:
            m.cell.weight_ih[:, 4 if target.use_plan_decoder else 1] += 0.5
    assert np.abs(run(twin, batch, plans).numpy() - run(base, batch, plans).numpy()).max() > 1e-3
    for wrong in (ModelConfig(hidden=8, use_plan_decoder=True), ModelConfig(hidden=16, use_planning=False),
                  VLSTMConfig(hidden=16)):
        with pytest.raises(ValueError, match="a warm start may add"):
            warm_start(base.state_dict(), base_cfg, wrong)
    if target.use_plan_decoder:  # the guide cannot be taken away again
        with pytest.raises(ValueError, match="a warm start may add"):
            warm_start(twin.state_dict(), target, dataclasses.replace(target, use_plan_decoder=False))
