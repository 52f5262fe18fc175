"""`epgsim train`: Adam, step decay, validation split by episode, early stopping, resume.

Deterministic on the CPU for a seed (seeded shuffling, deterministic kernels, no loader
workers). The checkpoint (`epgsim.predict.checkpoint`) rebuilds its model on its own and
carries the training config, the training data's content hash and the validation metrics;
``CKPT.state`` beside it holds the optimizer, schedule and RNG states for ``--resume``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path
from typing import Callable, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from epgsim.data.windows import target_points
from epgsim.errors import UserError
from epgsim.evaluate.metrics import STEPS_PER_S
from epgsim.inputs import json_ready, load_yaml

#: epg_mgcn_plan_decoder: EPG-MGCN plus epgsim's plan-reading decoders (`ModelConfig.use_plan_decoder`)
#: epg_mgcn_plan_kind: EPG-MGCN whose plan encoder reads the plan's kind (`ModelConfig.use_plan_kind`)
MODEL_NAMES = ("epg_mgcn", "epg_mgcn_plan_decoder", "epg_mgcn_plan_kind", "no_plan", "vlstm", "A1", "A2", "A3", "A4", "A5", "A6")


class TrainConfig(BaseModel):
    """Training settings (a YAML file given with ``--config``; unknown keys are rejected)."""

    model_config = ConfigDict(extra="forbid", frozen=True, protected_namespaces=())

    model: Literal[MODEL_NAMES] = "epg_mgcn"  # type: ignore[valid-type]
    hidden: int = Field(32, ge=4, le=512)
    lr: float = Field(1e-3, gt=0, le=1.0)
    batch_size: int = Field(128, ge=1, le=8192)
    epochs: int = Field(12, ge=1, le=1000)
    lr_milestones: tuple[int, ...] = (8, 11)  # epochs after which the rate is multiplied by lr_gamma
    lr_gamma: float = Field(0.1, gt=0, le=1.0)
    val_fraction: float = Field(0.1, ge=0.0, lt=1.0)
    patience: int = Field(3, ge=1, le=1000)  # epochs without a better validation ADE before stopping
    max_windows: int | None = Field(None, ge=1)  # deterministic subsample of the data
    #: deterministic subsample of whole episodes (scene ids): unlike ``max_windows`` it keeps
    #: every decision group (main line and branches) whole, which the plan-effect loss needs
    max_episodes: int | None = Field(None, ge=1)
    grad_clip: float = Field(5.0, gt=0)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    threads: int = Field(2, ge=1, le=256)
    max_bad_batches: int = Field(20, ge=0)  # NaN guard: non-finite losses tolerated before aborting
    #: loss weight of the neighbours behind the ego (local x < 0 at the current step) in planned
    #: windows, against 1 for every other agent: the plan effect lives in the followers' futures,
    #: a small share of all agents' points, so the plain ADE loss hardly asks for it (1: the ADE)
    planned_behind_weight: float = Field(1.0, ge=1.0, le=100.0)
    #: weight of the plan-effect loss (`base.plan_effect_loss`) added to the ADE loss: at every
    #: step ``pair_groups`` decision groups (`dataset.decision_groups`: the main line's window
    #: and its counterfactual branches) drawn at random; 0: the ADE loss alone
    pair_loss_weight: float = Field(0.0, ge=0.0, le=100.0)
    pair_groups: int = Field(8, ge=1, le=1024)
    #: where the plan-effect loss draws its decision groups: another generated dataset (split
    #: by episode as the training data is; its validation split's groups give the validation
    #: plan-effect error), so that the ADE loss keeps the training data's windows while the
    #: pair loss asks for the effects of other plans; None: the training data's own groups
    pair_data: str | None = None
    #: `ModelConfig.lateral_scale` of an EPG-MGCN-family model (1: the lateral inputs scaled as
    #: the longitudinal ones); ignored by V-LSTM
    lateral_scale: float = Field(1.0, gt=0, le=100.0)
    #: stop after this many optimiser steps in all (the epoch it falls in ends there, with its
    #: validation and checkpoint): a fine-tune shorter than one epoch; None: every epoch in full
    max_steps: int | None = Field(None, ge=1)
    #: every this many optimiser steps, also write the weights of that moment, with their own
    #: validation, to ``OUT.step<N>.pt`` (`snapshot_path`): the training's path in one run, each
    #: snapshot the weights that a ``max_steps: N`` run ends its training with (its ``.state``;
    #: its checkpoint too where the last epoch is its best, as in a one-epoch run; tested)
    snapshot_every: int | None = Field(None, ge=1)


def load_train_config(path: str | None, **overrides) -> TrainConfig:
    data: dict = {}
    if path:
        data = load_yaml(path) or {}  # InputError (a UserError) naming the file
        if not isinstance(data, dict):
            raise UserError(f"{path}: must be a mapping of keys to values")
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        # strict types as JSON has them (no bool for a number), as for scenarios
        return TrainConfig.model_validate_json(json.dumps(json_ready(data)), strict=True)
    except ValidationError as e:
        from epgsim.scenario import format_validation_error

        raise UserError("\n".join(f"{path or '<options>'}: {format_validation_error(err)}" for err in e.errors())) from None


def build_model(cfg: TrainConfig):
    """(model, config) for a model name."""
    from epgsim.predict.baselines import VLSTM, VLSTMConfig
    from epgsim.predict.model import EPGMGCN, ModelConfig

    if cfg.model == "vlstm":
        mc = VLSTMConfig(hidden=cfg.hidden)
        return VLSTM(mc), mc
    common = dict(hidden=cfg.hidden, lateral_scale=cfg.lateral_scale)
    if cfg.model == "epg_mgcn":
        mc = ModelConfig(**common)
    elif cfg.model == "epg_mgcn_plan_decoder":
        mc = ModelConfig(**common, use_plan_decoder=True)
    elif cfg.model == "epg_mgcn_plan_kind":
        mc = ModelConfig(**common, use_plan_kind=True)
    elif cfg.model == "no_plan":
        mc = ModelConfig.no_plan(**common)
    else:
        mc = ModelConfig.ablation(cfg.model, **common)
    return EPGMGCN(mc), mc


def data_provenance(path: str) -> dict:
    """What the training data were made from: a generated dataset's scenario (name, file, content
    hash, the fields its family varies) or, for NGSIM CSV, ``{"ngsim": True}``."""
    from epgsim.data.generate import MANIFEST_NAME, load_manifest

    p = Path(path)
    if p.is_dir() and (p / MANIFEST_NAME).is_file():
        m = load_manifest(p)
        return {k: m.get(k) for k in ("scenario", "scenario_path", "scenario_hash", "backend", "family")}
    return {"ngsim": True}


def data_fingerprint(path: str) -> str:
    """The training data's identity: a generated dataset's content hash, or a hash of the NGSIM
    files' bytes."""
    from epgsim.data.generate import MANIFEST_NAME, load_manifest

    p = Path(path)
    if p.is_dir() and (p / MANIFEST_NAME).is_file():
        return load_manifest(p)["content_hash"]
    files = sorted(p.glob("*.csv")) if p.is_dir() else [p]
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def subsample(windows: list, n: int | None, seed: int) -> list:
    if n is None or n >= len(windows):
        return windows
    idx = np.sort(np.random.default_rng([seed, 7]).choice(len(windows), n, replace=False))
    return [windows[i] for i in idx]


def subsample_episodes(windows: list, n: int | None, seed: int) -> list:
    """The windows of ``n`` of the distinct scene ids (sorted, drawn without replacement by
    ``numpy.random.default_rng([seed, 11])``), in their order; all of them when ``n`` is None
    or at least their number."""
    if n is None:
        return windows
    scenes = sorted({w.scene_id for w in windows})
    if n >= len(scenes):
        return windows
    keep = {scenes[i] for i in np.random.default_rng([seed, 11]).choice(len(scenes), n, replace=False)}
    return [w for w in windows if w.scene_id in keep]


def snapshot_path(out: str | Path, step: int) -> Path:
    """Where ``snapshot_every`` writes the weights after ``step`` optimiser steps."""
    out = Path(out)
    return out.with_name(f"{out.stem}.step{step:06d}{out.suffix}")


def _forward(model, b: dict) -> torch.Tensor:
    """The model on a training batch (`collate_windows`), each window's own ego future as its
    plan, and its kind for a model that reads it."""
    from epgsim.predict.base import plan_kind_kwargs

    return model(b["history"], b["history_valid"], b["category"], b["agent_mask"], b["ego_plan"],
                 **plan_kind_kwargs(model, b["kind"]))


def batch_loss(model, b: dict, planned_behind_weight: float = 1.0) -> torch.Tensor:
    from epgsim.data.windows import WINDOW_KINDS
    from epgsim.predict.base import displacement_loss

    pred = _forward(model, b)
    weight = None
    if planned_behind_weight != 1.0:
        planned = b["kind"] == WINDOW_KINDS.index("planned")  # (B,)
        behind = b["history"][:, :, -1, 0] < 0  # (B, N): local x at the current step
        weight = 1.0 + (planned_behind_weight - 1.0) * (planned[:, None] & behind).float()
    return displacement_loss(pred, b["future"], b["future_valid"], b["agent_mask"], agent_weight=weight)


def pair_loss(model, windows: list, groups: list, gen: torch.Generator, n: int) -> torch.Tensor:
    """`base.plan_effect_loss` on ``n`` of ``groups`` drawn with ``gen`` (with replacement)."""
    from epgsim.data.dataset import collate_groups
    from epgsim.predict.base import plan_effect_loss

    pick = torch.randint(len(groups), (n,), generator=gen).tolist()
    b = collate_groups(windows, [groups[k] for k in pick])
    return plan_effect_loss(_forward(model, b), b["future"], b["future_valid"], b["agent_mask"], b["ref"])


def validation_plan_effect(model, windows: list, groups: list) -> tuple[float, float]:
    """(mean plan-effect error, mean true plan effect) [m] over the neighbours of every
    non-reference window of ``groups``: `epgsim eval`'s offline measure
    (`epgsim.predict.evaluation.plan_effect`, all neighbours)."""
    from epgsim.predict.evaluation import plan_effect, torch_predictor

    r = plan_effect({"m": torch_predictor(model)}, windows, groups)["m"]["all"]  # puts the model in eval mode
    model.train()
    return r["error_m"], r["true_m"]


def validation_ade(model, windows: list, batch_size: int) -> float:
    """ADE [m] of the non-ego agents over ``windows`` (`validation_metrics`)."""
    return validation_metrics(model, windows, batch_size)["ade"]


@torch.inference_mode()
def validation_metrics(model, windows: list, batch_size: int) -> dict[str, float]:
    """Of the non-ego agents over ``windows``: ``ade`` [m] (mean over valid points), ``fde_5s``
    and ``rmse_5s`` [m] (mean and root mean square error at 5 s, step 25 of the future as in
    `epgsim.evaluate.metrics`, over agents valid there; NaN where none is). The
    windows go in batches sorted by their number of agents, each padded to its own largest scene
    (as `epgsim.predict.evaluation.predict_all`: the same result, a fraction of the padding)."""
    from epgsim.data.dataset import collate_windows

    model.eval()
    windows = sorted(windows, key=lambda w: w.n_agents)
    total, count, last, last_sq, n_last = 0.0, 0, 0.0, 0.0, 0
    k5 = 5 * STEPS_PER_S - 1
    for i in range(0, len(windows), batch_size):
        b = collate_windows(windows[i:i + batch_size])
        pred = _forward(model, b)
        m = b["future_valid"] & b["agent_mask"][..., None]
        m[:, 0] = False
        err = torch.linalg.vector_norm(pred - b["future"], dim=-1)
        total += float(err[m].sum())
        count += int(m.sum())
        e5 = err[..., k5][m[..., k5]].double()
        last += float(e5.sum())
        last_sq += float((e5 * e5).sum())
        n_last += int(e5.numel())
    model.train()
    nan = math.nan
    at5 = {"fde_5s": last / n_last, "rmse_5s": (last_sq / n_last) ** 0.5} if n_last else {"fde_5s": nan, "rmse_5s": nan}
    return {"ade": total / max(count, 1), **at5}


def train(cfg: TrainConfig, data: str, out: str, resume: bool = False, progress: bool = True,
          log: Callable[[str], None] = print, init: str | None = None) -> dict:
    """Train, write the checkpoint ``out`` (best validation ADE) and ``out.state``; returns the
    checkpoint's metadata. ``init``: start from that checkpoint's weights (fine-tuning; its
    model must match ``cfg``)."""
    from torch.utils.data import DataLoader
    from tqdm import tqdm

    from epgsim.data.dataset import collate_windows, open_windows, split_by_episode
    from epgsim.predict import checkpoint

    init_info = None
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(cfg.seed)
    windows = subsample(subsample_episodes(open_windows(data), cfg.max_episodes, cfg.seed), cfg.max_windows, cfg.seed)
    if len(windows) < 2:
        raise UserError(f"{data}: needs at least 2 windows to train, found {len(windows)}")
    train_w, val_w = split_by_episode(windows, cfg.val_fraction, cfg.seed)
    if not val_w:
        val_w = train_w[-max(1, len(train_w) // 10):]
    for part, ws in (("training", train_w), ("validation", val_w)):
        if target_points(ws) == 0:
            raise UserError(f"{data}: no neighbour with a future in the {len(ws)} {part} windows (one vehicle "
                            f"alone, or too short a recording?): nothing to learn from or to judge by")
    fingerprint = data_fingerprint(data)
    if cfg.pair_data is not None and not Path(cfg.pair_data).exists():
        raise UserError(f"{data}: pair_data: {cfg.pair_data}: no such dataset")
    pair_fingerprint = None if cfg.pair_data is None else data_fingerprint(cfg.pair_data)
    model, mcfg = build_model(cfg)
    if init is not None:
        from epgsim.predict.checkpoint import CheckpointError, load, resolve

        try:
            base, base_cfg, base_meta = load(resolve(init))
        except CheckpointError as e:
            raise UserError(str(e)) from None
        state = base.state_dict()
        if base_cfg != mcfg:
            from epgsim.predict.model import warm_start

            try:  # the allowed differences: the guided decoder, the lateral scale (`warm_start`)
                state = warm_start(state, base_cfg, mcfg)
            except (ValueError, TypeError):
                raise UserError(f"{init}: its model ({base_cfg}) is not the one configured ({mcfg})") from None
        model.load_state_dict(state)
        # the starting checkpoint's own record travels with the fine-tune, so that one file tells
        # the whole training (its data, config, epochs and time), even where that file is gone
        init_info = {"path": str(init), "record": init_record(base_meta)}
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(cfg.lr_milestones), gamma=cfg.lr_gamma)
    gen = torch.Generator().manual_seed(cfg.seed)
    state_path = Path(str(out) + ".state")
    start_epoch, best, best_state, stale, history = 0, math.inf, None, 0, []
    if resume:
        if not state_path.is_file():
            raise UserError(f"{state_path}: no training state to resume from")
        try:
            st = torch.load(state_path, map_location="cpu", weights_only=True)
            model.load_state_dict(st["model"])
            opt.load_state_dict(st["optimizer"])
            sched.load_state_dict(st["scheduler"])
            gen.set_state(st["generator"])
            torch.set_rng_state(st["torch_rng"])
        except Exception as e:  # noqa: BLE001 - any damage to the file is the user's to know
            raise UserError(f"{state_path}: cannot resume: {e}") from None
        same = {k: v for k, v in cfg.model_dump(mode="json").items() if k != "epochs"}
        try:  # a state written before a setting existed gets that setting's default
            theirs = TrainConfig.model_validate(st["train_config"]).model_dump(mode="json")
        except ValidationError:
            theirs = st["train_config"]
        if st["data"] != fingerprint or {k: v for k, v in theirs.items() if k != "epochs"} != same:
            raise UserError(f"{state_path}: was trained on other data or with another config "
                            f"(only epochs may change on resume); start afresh")
        # the pair data by content too (the config holds only its path); a state written before
        # its hash was kept has no "pair_data" entry and is checked by path alone
        if "pair_data" in st and st["pair_data"] != pair_fingerprint:
            raise UserError(f"{state_path}: pair_data: {cfg.pair_data} holds other windows than the run "
                            f"being resumed was trained with; start afresh")
        start_epoch, best, stale, history = st["epoch"], st["best"], st["stale"], st["history"]
        best_state = st["best_model"]
        log(f"resuming after epoch {start_epoch} (best validation ADE {best:.3f} m)")
    loader = DataLoader(train_w, batch_size=cfg.batch_size, shuffle=True, generator=gen, collate_fn=collate_windows)
    from epgsim.data.dataset import decision_groups

    pair_w, pair_val_w, pair_source = train_w, val_w, data
    if cfg.pair_data is not None:
        if cfg.pair_loss_weight <= 0:
            raise UserError(f"{data}: pair_data: needs pair_loss_weight > 0")
        pair_source = cfg.pair_data
        try:
            pair_w, pair_val_w = split_by_episode(open_windows(cfg.pair_data), cfg.val_fraction, cfg.seed)
        except (OSError, ValueError) as e:
            raise UserError(f"pair_data: {cfg.pair_data}: {e}") from None
    train_groups = decision_groups(pair_w) if cfg.pair_loss_weight > 0 else []
    if cfg.pair_loss_weight > 0 and not train_groups:
        raise UserError(f"{pair_source}: pair_loss_weight > 0 needs decision groups (counterfactual branches "
                        f"of one decision, generation.branches_per_decision >= 1); its training split has none")
    val_groups = decision_groups(pair_val_w)
    bad = 0
    t0 = time.perf_counter()
    steps = sum(int(h.get("steps", 0)) for h in history)  # optimiser steps before this run (resume)
    snapshot_s = 0.0  # wall time spent validating snapshots: not part of a run that stops there

    def snapshot() -> None:
        nonlocal snapshot_s
        t1 = time.perf_counter()
        vm = validation_metrics(model, val_w, 512)
        ade = vm["ade"]
        entry = {"step": steps, "epoch": epoch + 1, "val_ade": ade, "val_fde_5s": vm["fde_5s"], "val_rmse_5s": vm["rmse_5s"]}
        if val_groups:
            entry["val_plan_effect_error"], entry["val_true_plan_effect"] = validation_plan_effect(model, pair_val_w, val_groups)
        # the wall time of a run with ``max_steps: step`` (its own validation, not the earlier snapshots')
        entry["wall_s"] = round(time.perf_counter() - t0 - snapshot_s, 1)
        # ``history`` keeps the finished epochs only; the snapshot's own record is beside it
        # (`epgsim.predict.tables.record_wall_s` counts both)
        meta = _meta(cfg, data, fingerprint, pair_fingerprint, windows, train_w, val_w, ade, history, bad, init_info)
        meta["snapshot"] = entry
        meta["val"] = vm  # the snapshot's own weights'
        path = snapshot_path(out, steps)
        checkpoint.save(path, model, mcfg, meta)
        snapshot_s += time.perf_counter() - t1
        log(f"step {steps}: validation ADE {ade:.3f} m; wrote {path}")

    model.train()
    for epoch in range(start_epoch, cfg.epochs):
        if stale >= cfg.patience or (cfg.max_steps is not None and steps >= cfg.max_steps):
            break
        bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", disable=not progress, leave=False)
        run_loss, n = 0.0, 0
        for b in bar:
            loss = batch_loss(model, b, cfg.planned_behind_weight)
            if not loss.requires_grad:  # no neighbour of the batch has a future: nothing to learn
                continue
            if train_groups:
                loss = loss + cfg.pair_loss_weight * pair_loss(model, pair_w, train_groups, gen, cfg.pair_groups)
            if not torch.isfinite(loss):
                bad += 1
                if bad > cfg.max_bad_batches:
                    raise UserError(f"{data}: training diverged: {bad} non-finite losses (lower lr in the training "
                                    f"config)")
                opt.zero_grad(set_to_none=True)
                continue
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            run_loss += loss.item()
            n += 1
            steps += 1
            bar.set_postfix(loss=f"{run_loss / n:.3f}")
            if cfg.max_steps is not None and steps >= cfg.max_steps:
                break  # the last step's state is the epoch's checkpoint: no snapshot of it
            if cfg.snapshot_every and steps % cfg.snapshot_every == 0:
                snapshot()
        bar.close()
        sched.step()
        vm = validation_metrics(model, val_w, 512)
        val = vm["ade"]
        # train_loss: the optimised loss, the ADE loss plus the weighted pair loss where it is on
        entry = {"epoch": epoch + 1, "train_loss": run_loss / max(n, 1), "val_ade": val, "val_fde_5s": vm["fde_5s"],
                 "val_rmse_5s": vm["rmse_5s"], "lr": opt.param_groups[0]["lr"], "steps": n}
        effect = ""
        if val_groups:
            entry["val_plan_effect_error"], entry["val_true_plan_effect"] = validation_plan_effect(model, pair_val_w, val_groups)
            effect = (f", validation plan-effect error {entry['val_plan_effect_error']:.3f} m "
                      f"of {entry['val_true_plan_effect']:.3f} m")
        # the epoch's validations included, the snapshots' not (`snapshot`)
        entry["wall_s"] = round(time.perf_counter() - t0 - snapshot_s, 1)
        if snapshot_s:
            entry["snapshot_validation_s"] = round(snapshot_s, 3)
        history.append(entry)
        log(f"epoch {epoch + 1}: train loss {run_loss / max(n, 1):.3f} m, validation ADE {val:.3f} m{effect}")
        if val < best - 1e-6:
            best, stale = val, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            stale += 1
        if best_state is None:
            raise UserError(f"{data}: training diverged: epoch {epoch + 1}'s validation ADE is not finite (lower lr "
                            f"in the training config, or check the data's coordinates)")
        meta = _meta(cfg, data, fingerprint, pair_fingerprint, windows, train_w, val_w, best, history, bad, init_info)
        current = {k: v.detach().clone() for k, v in model.state_dict().items()}
        model.load_state_dict(best_state)
        checkpoint.save(out, model, mcfg, meta)
        model.load_state_dict(current)
        _save_state(state_path, model, opt, sched, gen, epoch + 1, best, best_state, stale, history, fingerprint, cfg,
                    pair_fingerprint)
    model.load_state_dict(best_state)
    return _meta(cfg, data, fingerprint, pair_fingerprint, windows, train_w, val_w, best, history, bad, init_info)


#: what a fine-tune keeps of its starting checkpoint's metadata (``init_record``)
INIT_RECORD_KEYS = ("model_name", "init", "init_record", "train_config", "data", "val", "history", "snapshot")


def init_record(meta: dict) -> dict:
    return {k: meta.get(k) for k in INIT_RECORD_KEYS}


def _meta(cfg, data, fingerprint, pair_fingerprint, windows, train_w, val_w, best, history, bad, init_info=None) -> dict:
    return {
        "model_name": cfg.model,
        "init": None if init_info is None else init_info["path"],
        "init_record": None if init_info is None else init_info["record"],
        "train_config": cfg.model_dump(mode="json"),
        "data": {"path": str(data), "content_hash": fingerprint, "windows": len(windows),
                 "train_windows": len(train_w), "val_windows": len(val_w), **data_provenance(data)},
        "pair_data": None if pair_fingerprint is None else {"path": cfg.pair_data, "content_hash": pair_fingerprint},
        "val": _best_val(best, history),
        "history": history,
        "non_finite_batches": bad,
    }


def _best_val(best: float, history: list[dict]) -> dict:
    """The checkpoint's validation metrics: ``ade`` (the best epoch's, which the checkpoint
    holds), with that epoch's ``fde_5s`` and ``rmse_5s`` where its history row has them (rows
    written by versions before 2026-12-17 have the ADE only)."""
    out = {"ade": best}
    row = next((h for h in history if h.get("val_ade") == best), {})
    out.update({k: row[f"val_{k}"] for k in ("fde_5s", "rmse_5s") if f"val_{k}" in row})
    return out


def _save_state(path: Path, model, opt, sched, gen, epoch, best, best_state, stale, history, fingerprint, cfg,
                pair_fingerprint: str | None) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                "generator": gen.get_state(), "torch_rng": torch.get_rng_state(), "epoch": epoch, "best": best,
                "best_model": best_state, "stale": stale, "history": history, "data": fingerprint,
                "pair_data": pair_fingerprint, "train_config": cfg.model_dump(mode="json")}, tmp)
    os.replace(tmp, path)
