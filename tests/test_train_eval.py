"""Metrics, `epgsim train` and `epgsim eval` on tiny hand-built windows."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from epgsim.cli import main
from epgsim.data.shards import write_shard
from epgsim.data.windows import Window
from epgsim.evaluate import metrics as M
from epgsim.predict import checkpoint as ck
from epgsim.predict.evaluation import cv_predictor, evaluate, torch_predictor
from epgsim.predict.train import TrainConfig, train


def straight_window(speeds, lanes_y=(0.0, 3.7, -3.7), gaps=(0.0, 15.0, -12.0), kind="natural", scene="s0", cat=(0, 1, 2)):
    """Agents at constant speed along x: history and future exactly on a line."""
    n = len(speeds)
    th = np.arange(-15, 1) * 0.2
    tf = np.arange(1, 26) * 0.2
    hist = np.stack([np.stack([gaps[i] + speeds[i] * th, np.full(16, lanes_y[i])], -1) for i in range(n)])
    fut = np.stack([np.stack([gaps[i] + speeds[i] * tf, np.full(25, lanes_y[i])], -1) for i in range(n)])
    return Window(history=hist, history_valid=np.ones((n, 16), bool), future=fut, future_valid=np.ones((n, 25), bool),
                  category=np.array(cat[:n], np.int8), ids=np.arange(n, dtype=np.int64), size=np.tile([4.8, 1.9], (n, 1)),
                  lane=np.array([1, 0, 2][:n], np.int16), ego_plan=fut[0].copy(), origin=np.array([100.0, 5.55]),
                  heading_rad=0.0, t_s=3.0, kind=kind, frame=15, scene_id=scene, source="test")


def test_metrics_exact():
    err = np.zeros((1, 2, 25))
    err[0, 1, :] = np.arange(1, 26)  # agent 1: error grows 1 m per step
    valid = np.zeros((1, 2, 25), bool)
    valid[0, 1] = True
    s = M.summary(err, valid)
    assert s["ade"] == pytest.approx(13.0)
    assert s["fde_s"]["1"] == 5.0 and s["fde_s"]["5"] == 25.0
    assert s["rmse_s"]["2"] == 10.0
    assert s["agents"] == 1 and s["points"] == 25


def test_eval_cv_zero_error_on_straight_constant_speed():
    ws = [straight_window([20.0, 18.0, 22.0]), straight_window([10.0, 12.5, 9.0], kind="planned")]
    r = evaluate({"cv": cv_predictor()}, ws)
    m = r["models"]["cv"]
    assert m["ade"] == pytest.approx(0.0, abs=1e-5)  # float32 positions in batches
    assert m["rmse_s"]["5"] == pytest.approx(0.0, abs=1e-5)
    assert set(m["per_category"]) == {"truck", "motorcycle"}  # the ego (car) never counts
    assert r["windows_planned"] == 1 and m["planned_behind"]["agents"] == 1


def test_eval_counts_errors_of_a_wrong_predictor():
    ws = [straight_window([20.0, 18.0, 22.0])]
    still = lambda b: np.repeat(b["history"][:, :, -1:, :], 25, axis=2)  # noqa: E731 - predicts standing still
    m = evaluate({"still": still}, ws)["models"]["still"]
    # agent 1 at 18 m/s: error 18 * t; at 5 s 90 m
    assert m["fde_s"]["5"] == pytest.approx((90.0 + 110.0) / 2)


def test_predict_all_keeps_the_windows_order_across_scene_sizes():
    # windows of 3, 1 and 2 agents: predict_all batches them sorted by size, each padded to its
    # own largest scene; every row must come back where its window was
    from epgsim.predict.evaluation import predict_all

    ws = [straight_window([20.0, 18.0, 22.0]), straight_window([15.0], cat=(0,)),
          straight_window([10.0, 12.5], cat=(0, 2), kind="planned")]
    seen = []

    def still(b):  # stands still; records the agent count each batch is padded to
        seen.append(b["history"].shape[1])
        return np.repeat(b["history"][:, :, -1:, :], 25, axis=2)

    errs, valid, cat, behind, planned = predict_all({"still": still}, ws, batch_size=2)
    assert seen == [2, 3]  # sizes 1 and 2 together, padded to 2; then the 3-agent window alone
    t = np.arange(1, 26) * 0.2
    assert errs["still"].shape == (3, 3, 25) and valid.shape == (3, 3, 25)
    np.testing.assert_allclose(errs["still"][0, 1], 18.0 * t, rtol=1e-5)  # window 0, agent 1: 18 m/s
    np.testing.assert_allclose(errs["still"][0, 2], 22.0 * t, rtol=1e-5)
    np.testing.assert_allclose(errs["still"][2, 1], 12.5 * t, rtol=1e-5)  # window 2, agent 1: 12.5 m/s
    assert valid[0, 1:].all() and not valid[0, 0].any()  # the ego never counts
    assert not valid[1].any() and valid[2, 1].all() and not valid[2, 2].any()  # padding is not valid
    assert cat.tolist() == [[0, 1, 2], [0, 0, 0], [0, 2, 0]]
    assert behind.tolist() == [[False, False, True], [False, False, False], [False, False, False]]
    assert planned.tolist() == [False, False, True]


def tiny_dataset(tmp_path):
    rng = np.random.default_rng(0)
    windows = []
    for scene in range(6):
        for _ in range(12):
            v = rng.uniform(8, 25, 3)
            windows.append(straight_window(list(v), scene=f"s{scene}"))
    write_shard(tmp_path / "tiny.npz", windows, {"test": True})
    return tmp_path / "tiny.npz"


@pytest.mark.slow
def test_train_lowers_loss_checkpoint_round_trip_and_resume(tmp_path):
    data = tiny_dataset(tmp_path)
    cfg = TrainConfig(epochs=3, batch_size=16, hidden=8, lr=3e-3, val_fraction=0.34, patience=5, lr_milestones=(10,))
    out = tmp_path / "m.pt"
    meta = train(cfg, str(data), str(out), progress=False, log=lambda s: None)
    h = meta["history"]
    assert len(h) == 3 and h[-1]["train_loss"] < h[0]["train_loss"]
    model, _, extra = ck.load(out)
    assert extra["data"]["content_hash"] == meta["data"]["content_hash"]
    assert extra["val"]["ade"] == min(e["val_ade"] for e in h)
    # with the best epoch's 5 s errors, as `epgsim eval` computes them from the checkpoint on
    # the validation split
    from epgsim.data.dataset import open_windows, split_by_episode
    from epgsim.predict.evaluation import evaluate, torch_predictor

    best = min(h, key=lambda e: e["val_ade"])
    assert extra["val"]["fde_5s"] == best["val_fde_5s"] and extra["val"]["rmse_5s"] == best["val_rmse_5s"]
    _, val_w = split_by_episode(open_windows(str(data)), cfg.val_fraction, cfg.seed)
    ev = evaluate({"m": torch_predictor(model)}, val_w)["models"]["m"]
    assert extra["val"]["ade"] == pytest.approx(ev["ade"], rel=1e-5)
    assert extra["val"]["fde_5s"] == pytest.approx(ev["fde_s"]["5"], rel=1e-5)
    assert extra["val"]["rmse_5s"] == pytest.approx(ev["rmse_s"]["5"], rel=1e-5)
    # determinism: same seed, same weights
    out2 = tmp_path / "m2.pt"
    train(cfg, str(data), str(out2), progress=False, log=lambda s: None)
    m2, _, _ = ck.load(out2)
    for (k, a), (_, b) in zip(model.state_dict().items(), m2.state_dict().items()):
        assert torch.equal(a, b), k
    # resume: 2 epochs, then resume to 3 == 3 straight epochs
    out3 = tmp_path / "m3.pt"
    train(cfg.model_copy(update={"epochs": 2}), str(data), str(out3), progress=False, log=lambda s: None)
    train(cfg, str(data), str(out3), resume=True, progress=False, log=lambda s: None)
    m3, _, extra3 = ck.load(out3)
    assert len(extra3["history"]) == 3
    for (k, a), (_, b) in zip(model.state_dict().items(), m3.state_dict().items()):
        assert torch.equal(a, b), k


def test_cli_train_eval(tmp_path, capsys):
    data = tiny_dataset(tmp_path)
    cfg = tmp_path / "train.yaml"
    cfg.write_text("epochs: 1\nbatch_size: 16\nhidden: 8\n")
    out = tmp_path / "m.pt"
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(data), "--config", str(cfg), "--out", str(out)])
    assert e.value.code == 0
    with pytest.raises(SystemExit) as e:
        main(["eval", "--checkpoint", str(out), "--data", str(data), "--json", str(tmp_path / "r.json"),
              "--plots", str(tmp_path / "p")])
    assert e.value.code == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert set(r["models"]) == {"cv", "epg_mgcn"} and r["windows"] == 72
    assert set(r["models"]["cv"]["rmse_s"]) == {"1", "2", "3", "4", "5"}
    assert (tmp_path / "p" / "error_vs_horizon.png").is_file()


def test_cli_bad_config_and_checkpoint(tmp_path, capsys):
    data = tiny_dataset(tmp_path)
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("epochz: 1\n")
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(data), "--config", str(cfg), "--out", str(tmp_path / "m.pt")])
    assert e.value.code == 2 and "epochz: unknown key" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit) as e:
        main(["eval", "--checkpoint", str(bad), "--data", str(data)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and str(bad) in err and "Traceback" not in err


def test_cli_train_help_names_every_model(capsys):
    from epgsim.predict.train import MODEL_NAMES

    with pytest.raises(SystemExit) as e:
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())  # click wraps the help text
    assert e.value.code == 0
    listed = out.split("--model TEXT ")[1].split(" (overrides")[0]  # "epg_mgcn | ... | A1..A6"
    names = {n.strip() for n in listed.split("|")}
    ablations = {n for n in MODEL_NAMES if n[0] == "A" and n[1:].isdigit()}
    assert ablations == {f"A{i}" for i in range(1, 7)}
    assert names == (set(MODEL_NAMES) - ablations) | {"A1..A6"}


def test_shipped_default_checkpoint_loads_and_predicts():
    model, cfg, extra = ck.load(ck.resolve("default"))
    assert cfg.use_planning and cfg.use_plan_guidance and cfg.use_category_decoders
    assert len(extra["data"]["content_hash"]) == 64 and extra["val"]["ade"] > 0
    w = straight_window([20.0, 18.0, 22.0])
    r = evaluate({"cv": cv_predictor(), "default": torch_predictor(model)}, [w])
    assert np.isfinite(r["models"]["default"]["ade"])


def test_plan_signal_pairs_natural_and_planned_windows():
    import numpy as np

    from epgsim.data.windows import Window
    from epgsim.predict.tables import plan_signal

    def win(kind, shift_m, t_s=5.0):
        n = 3  # ego, a follower in its lane (x = -10), a leader in the left lane (x = +12)
        hist = np.zeros((n, 16, 2))
        hist[1, :, 0], hist[2, :, 0], hist[2, :, 1] = -10.0, 12.0, 3.7
        fut = np.zeros((n, 25, 2))
        fut[1, :, 0] = -10.0 + shift_m  # only the follower moves differently under the plan
        fut[2, :, 0] = 12.0
        return Window(history=hist, history_valid=np.ones((n, 16), bool), future=fut,
                      future_valid=np.ones((n, 25), bool), category=np.zeros(n, np.int8),
                      ids=np.array([0, 7, 9]), size=np.ones((n, 2)), lane=np.zeros(n, np.int16),
                      ego_plan=np.zeros((25, 2)), origin=np.zeros(2), heading_rad=0.0, t_s=t_s, kind=kind,
                      frame=0, scene_id="s", source="test")

    r = plan_signal([win("natural", 0.0), win("planned", -3.0), win("natural", 0.0, t_s=9.0)])
    assert r["pairs"] == 1  # the window at 9 s has no planned twin
    assert r["all_m"] == 1.5 and r["all_n"] == 2  # (3 + 0) / 2
    assert r["behind_m"] == 3.0 and r["behind_same_lane_m"] == 3.0 and r["behind_n"] == 1


def test_training_wall_time_adds_up_resumed_runs():
    from epgsim.predict.tables import training_wall_s

    one_run = [{"wall_s": 10.0}, {"wall_s": 25.0}, {"wall_s": 40.0}]
    resumed = [{"wall_s": 10.0}, {"wall_s": 25.0}, {"wall_s": 12.0}, {"wall_s": 30.0}]  # resumed after epoch 2
    assert training_wall_s(one_run) == 40.0
    assert training_wall_s(resumed) == 55.0
    assert training_wall_s([]) == 0.0


def test_planned_behind_weight_weights_the_followers_of_planned_windows():
    """Two windows (natural, planned), each with the ego, an agent ahead (error 1 m) and one
    behind (error 3 m) at every step: weight 4 on the planned window's follower only."""
    from epgsim.predict.base import displacement_loss
    from epgsim.predict.train import batch_loss

    B, N, H, F = 2, 3, 16, 25
    hist = torch.zeros(B, N, H, 2)
    hist[:, 1, :, 0], hist[:, 2, :, 0] = 10.0, -10.0  # local x: ahead, behind
    future = torch.zeros(B, N, F, 2)
    b = {"history": hist, "history_valid": torch.ones(B, N, H, dtype=torch.bool), "future": future,
         "future_valid": torch.ones(B, N, F, dtype=torch.bool), "category": torch.zeros(B, N, dtype=torch.long),
         "agent_mask": torch.ones(B, N, dtype=torch.bool), "ego_plan": torch.zeros(B, F, 2),
         "kind": torch.tensor([0, 1])}

    class Fixed(torch.nn.Module):  # predicts the future off by 1 m (ahead) and 3 m (behind)
        def forward(self, history, history_valid, category, agent_mask, ego_plan):
            out = torch.zeros(B, N, F, 2)
            out[:, 1, :, 1], out[:, 2, :, 1] = 1.0, 3.0
            return out

    assert float(batch_loss(Fixed(), b)) == pytest.approx(2.0, abs=1e-5)  # the plain ADE
    # natural: 1 and 3 (weight 1 each); planned: 1 (weight 1) and 3 (weight 4)
    assert float(batch_loss(Fixed(), b, 4.0)) == pytest.approx((1 + 3 + 1 + 4 * 3) / 7, abs=1e-5)
    w = torch.tensor([[1.0, 1.0, 2.0]])
    loss = displacement_loss(Fixed()(None, None, None, None, None)[:1], future[:1], b["future_valid"][:1],
                             b["agent_mask"][:1], agent_weight=w)
    assert float(loss) == pytest.approx((1 + 2 * 3) / 3, abs=1e-5)
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        TrainConfig(planned_behind_weight=0.5)


def test_plan_kind_model_trains_and_evaluates_with_each_windows_kind(tmp_path):
    """epg_mgcn_plan_kind: training and `epgsim eval` hand each window's kind to the model
    (0 natural, 1 planned); the closed loop's `TorchPredictor.predict` gives 1."""
    from epgsim.predict.base import TorchPredictor, collate, plan_kind_kwargs
    from epgsim.predict.model import EPGMGCN, ModelConfig

    torch.manual_seed(0)
    m = EPGMGCN(ModelConfig(hidden=8, use_plan_kind=True)).eval()
    with torch.no_grad():
        for dec in m.decoders.members:
            dec.head.weight.normal_(0, 0.5)
    nat = straight_window([20.0, 25.0, 18.0], kind="natural")
    pla = straight_window([20.0, 25.0, 18.0], kind="planned")
    r_nat = evaluate({"m": torch_predictor(m)}, [nat])["models"]["m"]["ade"]
    r_pla = evaluate({"m": torch_predictor(m)}, [pla])["models"]["m"]["ade"]
    assert r_nat != r_pla  # the same window, read as recorded and as counterfactual
    p = TorchPredictor(m)
    one = p.predict(pla, pla.ego_plan[None])
    b = collate([pla])
    np.testing.assert_allclose(one, p.predict_batch(b, pla.ego_plan[None, None], np.array([1]))[0], atol=1e-6)
    assert np.abs(one - p.predict_batch(b, pla.ego_plan[None, None], np.array([0]))[0]).max() > 1e-4
    assert plan_kind_kwargs(m, None) == {} and plan_kind_kwargs(torch.nn.Linear(1, 1), np.array([1])) == {}

    rng = np.random.default_rng(1)
    ws = [straight_window(list(rng.uniform(8, 25, 3)), kind=("planned" if i % 2 else "natural"), scene=f"s{i % 4}")
          for i in range(48)]
    write_shard(tmp_path / "pk.npz", ws, {"test": True})
    cfg = TrainConfig(model="epg_mgcn_plan_kind", hidden=8, epochs=3, batch_size=16, lr=3e-3,
                      lr_milestones=(10,), val_fraction=0.25, patience=5, threads=1)
    meta = train(cfg, str(tmp_path / "pk.npz"), str(tmp_path / "m.pt"), progress=False, log=lambda _: None)
    assert meta["history"][-1]["train_loss"] < meta["history"][0]["train_loss"]
    loaded, _, _ = ck.load(tmp_path / "m.pt")
    assert loaded.config.use_plan_kind


@pytest.mark.slow
def test_fine_tune_carries_the_record_of_its_starting_checkpoints(tmp_path):
    """`--init`: the fine-tune's checkpoint holds its starting checkpoint's training record, so
    that `training_chain` tells every stage from one file, even once the earlier files are gone."""
    from epgsim.predict.tables import training_chain, training_wall_s

    data = tiny_dataset(tmp_path)
    cfg = TrainConfig(epochs=2, batch_size=16, hidden=8, val_fraction=0.34, lr_milestones=(10,), threads=1)
    quiet = dict(progress=False, log=lambda s: None)
    train(cfg, str(data), str(tmp_path / "a.pt"), **quiet)
    train(cfg.model_copy(update={"epochs": 1, "lr": 1e-4}), str(data), str(tmp_path / "b.pt"), init=str(tmp_path / "a.pt"), **quiet)
    train(cfg.model_copy(update={"epochs": 1, "lr": 1e-5}), str(data), str(tmp_path / "c.pt"), init=str(tmp_path / "b.pt"), **quiet)
    (tmp_path / "a.pt").unlink()
    (tmp_path / "b.pt").unlink()
    _, _, meta = ck.load(tmp_path / "c.pt")
    chain = training_chain(meta)
    assert [len(m["history"]) for m in chain] == [2, 1, 1]
    assert [m["train_config"]["lr"] for m in chain] == [cfg.lr, 1e-4, 1e-5]
    assert chain[1]["init"] == str(tmp_path / "a.pt") and chain[0]["init"] is None
    assert sum(training_wall_s(m["history"]) for m in chain) > training_wall_s(meta["history"])
    # a record from before `init_record` (the start only by its path): read from that path; a
    # checkpoint fine-tuned in place (its start is itself) is one stage, not a loop
    train(cfg, str(data), str(tmp_path / "d.pt"), **quiet)
    _, _, d_meta = ck.load(tmp_path / "d.pt")
    assert len(training_chain({**meta, "init": str(tmp_path / "d.pt"), "init_record": None})) == 2
    assert training_chain({**d_meta, "init": str(tmp_path / "d.pt"), "init_record": None}) == [
        {**d_meta, "init": str(tmp_path / "d.pt"), "init_record": None}]


def test_accuracy_sections_merge_the_reports_of_one_test_set(tmp_path):
    from epgsim.predict.tables import _merged

    def rep(windows, **models):
        return {"windows": windows, "windows_planned": 1, "models": models}

    (tmp_path / "a.json").write_text(json.dumps(rep(10, cv={"ade": 2.0}, no_plan={"ade": 1.5}, epg_mgcn={"ade": 1.2})))
    (tmp_path / "b.json").write_text(json.dumps(rep(10, cv={"ade": 2.0}, epg_mgcn={"ade": 1.0})))
    (tmp_path / "c.json").write_text(json.dumps(rep(11, cv={"ade": 2.1})))
    m = _merged(tmp_path, ("a.json", "b.json"))
    assert {k: v["ade"] for k, v in m["models"].items()} == {"cv": 2.0, "no_plan": 1.5, "epg_mgcn": 1.0}
    assert _merged(tmp_path, ("a.json", "missing.json")) is None
    with pytest.raises(ValueError, match="not the same test set"):
        _merged(tmp_path, ("a.json", "c.json"))


def test_accuracy_tables_show_what_the_sections_file_lists(tmp_path):
    """`write_accuracy_tables`: the sections, rows and titles come from the sections file (its
    eval files relative to DIR); a section whose file is missing is left out; a bad sections file
    names the file and field."""
    from epgsim.errors import UserError
    from epgsim.predict.tables import write_accuracy_tables

    def model(ade):
        return {"ade": ade, "fde_s": {"5": 2 * ade}, "rmse_s": {k: ade for k in "12345"}, "category_weighted_ade": ade,
                "planned": {"ade": ade}, "planned_behind": {"ade": float("nan")}}

    (tmp_path / "eval_a.json").write_text(json.dumps(
        {"windows": 10, "windows_planned": 0, "models": {"cv": model(2.0), "epg_mgcn": model(1.0), "other": model(9.0)}}))
    (tmp_path / "eval_abl.json").write_text(json.dumps({"windows": 10, "models": {"A2": model(1.5), "A1": model(1.6)}}))
    sections = tmp_path / "config" / "tables.yaml"
    sections.parent.mkdir()
    sections.write_text(
        "intro: Some words.\nrows: [epg_mgcn, cv]\ncomponents: {A1: base, A2: more}\n"
        "test_sets:\n  - {key: set_a, title: The A set, files: [eval_a.json]}\n"
        "  - {key: gone, title: Missing, files: [eval_missing.json]}\n"
        "ablations:\n  - {key: abl, title: The ablation, file: eval_abl.json}\n")
    md, js = write_accuracy_tables(tmp_path, sections=sections)
    text, out = md.read_text(), json.loads(js.read_text())
    assert (md, js) == (tmp_path / "accuracy.md", tmp_path / "accuracy.json")
    assert f"--sections {sections.as_posix()}`" in text.splitlines()[2]
    assert "Some words." in text and "## The A set" in text and "Missing" not in text
    assert text.index("| epg_mgcn | 1.000") < text.index("| cv | 2.000") and "other" not in text
    assert "EPG-MGCN / CV: ADE 0.500" in text and text.index("| A1 | base |") < text.index("| A2 | more |")
    assert set(out) == {"set_a", "abl"} and list(out["set_a"]["models"]) == ["cv", "epg_mgcn"]  # sorted keys
    sections.write_text("rows: [cv]\ntest_sets: [{key: a, files: [eval_a.json]}]\n")
    with pytest.raises(UserError, match=r"tables.yaml: test_sets\[0\]\.title: required"):
        write_accuracy_tables(tmp_path, sections=sections)
    with pytest.raises(UserError, match=r"missing.yaml: no such file"):
        write_accuracy_tables(tmp_path, sections=tmp_path / "missing.yaml")


def test_tables_module_table_takes_dir_and_sections(tmp_path, capsys):
    """``python -m epgsim.predict.tables table DIR --sections FILE``: as `epgsim tables`; a
    missing or bad sections file is one message naming it, exit 2."""
    from epgsim.predict.tables import main

    (tmp_path / "eval_a.json").write_text(json.dumps({"windows": 3, "windows_planned": 0, "models": {}}))
    sections = tmp_path / "s.yaml"
    sections.write_text("rows: [cv]\ntest_sets: [{key: a, title: A, files: [eval_a.json]}]\n")
    main(["table", str(tmp_path), "--sections", str(sections)])
    assert capsys.readouterr().out.split() == [str(tmp_path / "accuracy.md"), str(tmp_path / "accuracy.json")]
    assert json.loads((tmp_path / "accuracy.json").read_text()) == {"a": {"windows": 3, "windows_planned": 0, "models": {}}}
    for bad in (tmp_path / "missing.yaml", tmp_path / "eval_a.json"):
        with pytest.raises(SystemExit) as e:
            main(["table", str(tmp_path), "--sections", str(bad)])
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.startswith(f"error: {bad}: ") and len(err.strip().splitlines()) == 1


def test_subsample_episodes_keeps_whole_episodes():
    from epgsim.predict.train import subsample_episodes

    ws = [SimpleNamespace(scene_id=f"ep{i % 4}", k=i) for i in range(12)]
    got = subsample_episodes(ws, 2, seed=0)
    kept = {w.scene_id for w in got}
    assert len(kept) == 2
    assert [w.k for w in got] == [w.k for w in ws if w.scene_id in kept]  # whole, in order
    assert subsample_episodes(ws, 2, seed=0) == got  # deterministic
    assert subsample_episodes(ws, None, 0) is ws and subsample_episodes(ws, 4, 0) is ws


def test_init_may_add_the_guide_and_rescale_but_not_change_the_model(tmp_path):
    """`train(init=...)` starts a guided, lateral-scaled model from a plain one (`warm_start`),
    and names the file when the models differ in anything else."""
    from epgsim.errors import UserError

    data = tiny_dataset(tmp_path)
    cfg = TrainConfig(epochs=1, batch_size=16, hidden=8, val_fraction=0.34, lr_milestones=(10,), threads=1)
    quiet = dict(progress=False, log=lambda s: None)
    train(cfg, str(data), str(tmp_path / "a.pt"), **quiet)
    twin = cfg.model_copy(update={"model": "epg_mgcn_plan_decoder", "lateral_scale": 10.0, "lr": 1e-4})
    train(twin, str(data), str(tmp_path / "b.pt"), init=str(tmp_path / "a.pt"), **quiet)
    m, mc, _ = ck.load(tmp_path / "b.pt")
    assert mc.use_plan_decoder and mc.lateral_scale == 10.0
    with pytest.raises(UserError, match="a.pt: its model"):
        train(cfg.model_copy(update={"model": "vlstm"}), str(data), str(tmp_path / "c.pt"),
              init=str(tmp_path / "a.pt"), **quiet)


@pytest.mark.slow
def test_snapshots_are_the_checkpoints_that_max_steps_ends_with(tmp_path):
    """``snapshot_every``: the weights after N steps, with their own validation, in one run; the
    same weights as a run with ``max_steps: N``, and taking them changes nothing after."""
    from epgsim.predict.train import snapshot_path

    data = tiny_dataset(tmp_path)  # 4 training scenes of 12 windows: 3 steps per epoch of 16
    cfg = TrainConfig(epochs=2, batch_size=16, hidden=8, lr=3e-3, val_fraction=0.34, patience=5,
                      lr_milestones=(10,), threads=1)
    quiet = dict(progress=False, log=lambda s: None)

    def current(out):  # the weights the run ended with (its .state), not the best epoch's
        return torch.load(str(out) + ".state", map_location="cpu", weights_only=True)["model"]

    meta = train(cfg.model_copy(update={"snapshot_every": 2}), str(data), str(tmp_path / "a.pt"), **quiet)
    assert [p.name for p in sorted(tmp_path.glob("a.step*.pt"))] == ["a.step000002.pt", "a.step000004.pt",
                                                                   "a.step000006.pt"]
    assert [h["steps"] for h in meta["history"]] == [3, 3] and meta["history"][-1]["snapshot_validation_s"] > 0
    snap, _, snap_meta = ck.load(snapshot_path(tmp_path / "a.pt", 4))
    assert snap_meta["snapshot"]["step"] == 4 and snap_meta["snapshot"]["epoch"] == 2
    assert snap_meta["val"]["ade"] == snap_meta["snapshot"]["val_ade"] and len(snap_meta["history"]) == 1
    # its record: the finished epoch and its own partial one (the time, the report's table)
    from epgsim.predict.tables import record_wall_s, training_record

    assert record_wall_s(snap_meta) == snap_meta["snapshot"]["wall_s"] >= snap_meta["history"][0]["wall_s"]
    rows = training_record(snap_meta)
    assert "4 optimiser steps" in rows[0] and rows[-1].startswith("| 2 (step 4, snapshot) | - |")
    train(cfg.model_copy(update={"max_steps": 4}), str(data), str(tmp_path / "b.pt"), **quiet)
    b = current(tmp_path / "b.pt")
    for k, v in snap.state_dict().items():
        assert torch.equal(v, b[k]), k
    _, _, b_meta = ck.load(tmp_path / "b.pt")
    assert [h["steps"] for h in b_meta["history"]] == [3, 1]
    train(cfg, str(data), str(tmp_path / "c.pt"), **quiet)
    a, c = current(tmp_path / "a.pt"), current(tmp_path / "c.pt")
    assert all(torch.equal(a[k], c[k]) for k in c)
    assert not all(torch.equal(a[k], b[k]) for k in b)


@pytest.mark.slow
def test_step_decay_early_stopping_nan_guard_and_resume_checks(tmp_path, monkeypatch):
    """The training loop's schedule, stop, guard and resume checks on the tiny dataset."""
    from epgsim.errors import UserError
    from epgsim.predict import train as T

    data = tiny_dataset(tmp_path)
    quiet = dict(progress=False, log=lambda s: None)
    base = TrainConfig(epochs=3, batch_size=16, hidden=8, lr=3e-3, val_fraction=0.34, patience=5, lr_milestones=(1, 2),
                       lr_gamma=0.5)
    # step decay: x0.5 after epochs 1 and 2 (each entry records the rate the next epoch uses)
    h = train(base, str(data), str(tmp_path / "a.pt"), **quiet)["history"]
    assert [e["lr"] for e in h] == pytest.approx([1.5e-3, 7.5e-4, 7.5e-4])
    # early stopping: at a rate too small to move the validation ADE, patience 1 stops after epoch 2
    h = train(base.model_copy(update={"lr": 1e-12, "epochs": 6, "patience": 1}), str(data), str(tmp_path / "b.pt"),
              **quiet)["history"]
    assert len(h) == 2
    # resume refuses other data, and a run without a state
    other = tmp_path / "other"
    other.mkdir()
    write_shard(other / "o.npz", [straight_window([10.0, 12.0, 14.0], scene=f"o{i}") for i in range(8)], {"test": True})
    with pytest.raises(UserError, match="other data or with another config"):
        train(base, str(other / "o.npz"), str(tmp_path / "a.pt"), resume=True, **quiet)
    with pytest.raises(UserError, match="no training state"):
        train(base, str(data), str(tmp_path / "none.pt"), resume=True, **quiet)
    # NaN guard: non-finite losses are skipped, up to max_bad_batches, then one clear error; the
    # checkpoint already at the path is left as it was
    before = (tmp_path / "a.pt").read_bytes()
    monkeypatch.setattr(T, "batch_loss", lambda model, b, w=1.0: model.parameters().__next__().sum() * float("nan"))
    with pytest.raises(UserError, match="training diverged: 3 non-finite losses"):
        train(base.model_copy(update={"max_bad_batches": 2}), str(data), str(tmp_path / "a.pt"), **quiet)
    assert (tmp_path / "a.pt").read_bytes() == before
