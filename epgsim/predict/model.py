"""EPG-MGCN: ego-planning guided multi-graph convolutional network (paper Sec. IV).

Pipeline (Fig. 1 of the paper), per window:

1. node features from the history (below); the four graphs of `epgsim.predict.graphs` at each
   observed step, each normalised (column sums, identity added) with 2 hops;
2. one branch of ``n_blocks`` `GraphConvBlock` s per enabled graph -> F_dist, F_vis, F_plan, F_cat;
3. fusion: the branch features stacked along channels, 1x1 conv (a linear map over channels
   applied at every agent and step), ReLU -> F_graphs (T x N x C);
4. planning-guided prediction (PGP): ego plan -> `PlanEncoder` -> code (C), tiled over agents
   and steps, stacked with F_graphs, 1x1 conv, ReLU -> F_fusion;
5. category-specific GRU encoder-decoders (CS-GRU): each agent's F_fusion (T x C) goes through
   the `TrajectoryDecoder` of its category (or the single shared one when
   ``use_category_decoders`` is off), rolled out for the 25 future steps.

Node features (a choice; the paper only says "coordinates"): at every observed step
``[x, y] / 20 m, [vx, vy] / 10 m/s, valid``, zero where the agent is not observed. Absolute
LOCAL positions rather than positions relative to each agent's own current position: the graph
edges carry only scalar weights, so where an agent is relative to the others (and to the ego,
the local frame's origin) must be in the node features, or the network could not tell a car 5 m
ahead from one 5 m behind; the local frame already makes these positions ego-relative and
heading-invariant. Velocities (finite differences: backward, forward at an agent's first
observed step) are given explicitly so that the first layer does not have to learn to
difference positions.

The ego (agent 0) is not predicted, as in the paper: its row of the output is the plan itself.
Padded agents (mask False) get no edges, are not decoded and come out as zeros.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import nn

from epgsim.core import N_FUTURE, N_HISTORY, STEP_S
from epgsim.predict import graphs_torch as gt
from epgsim.predict.layers import (
    CONFIG_MAX,
    POS_SCALE_M,
    VEL_SCALE_MPS,
    GraphConvBlock,
    GroupedDecoders,
    PlanEncoder,
    TrajectoryDecoder,
)

N_FEATURES = 5

#: the paper's ablation rows (Table II): which components are on
ABLATION_ROWS = {
    "A1": dict(use_distance=True, use_visibility=False, use_planning=False, use_category=False,
               use_plan_guidance=False, use_category_decoders=False),
    "A2": dict(use_distance=True, use_visibility=True, use_planning=False, use_category=False,
               use_plan_guidance=False, use_category_decoders=False),
    "A3": dict(use_distance=True, use_visibility=True, use_planning=True, use_category=False,
               use_plan_guidance=False, use_category_decoders=False),
    "A4": dict(use_distance=True, use_visibility=True, use_planning=True, use_category=True,
               use_plan_guidance=False, use_category_decoders=False),
    "A5": dict(use_distance=True, use_visibility=True, use_planning=True, use_category=True,
               use_plan_guidance=True, use_category_decoders=False),
    "A6": dict(use_distance=True, use_visibility=True, use_planning=True, use_category=True,
               use_plan_guidance=True, use_category_decoders=True),
}


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild an `EPGMGCN` (the checkpoint stores it as a dict).

    hidden: C, channels of every block, of the plan code and of the GRUs.
    n_blocks: graph convolution blocks per branch (paper: "several"; 2 here).
    n_hops: hops of every graph (paper: 2).
    """

    hidden: int = 32
    n_blocks: int = 2
    n_hops: int = 2
    history_steps: int = N_HISTORY
    future_steps: int = N_FUTURE
    n_categories: int = 3
    dt_s: float = STEP_S
    distance_threshold_m: float = 10.0
    plan_beta_deg: float = 20.0
    stop_speed_mps: float = 0.1
    use_distance: bool = True
    use_visibility: bool = True
    use_planning: bool = True
    use_category: bool = True
    use_plan_guidance: bool = True
    use_category_decoders: bool = True
    #: epgsim extension (not in the paper; off in every paper row): the decoders read the ego's
    #: planned position at each future step (`epgsim.predict.layers.TrajectoryDecoder`)
    use_plan_decoder: bool = False
    #: epgsim extension (not in the paper; off in every paper row): the plan encoder also reads
    #: the plan's kind, 1 for a counterfactual plan (planned windows, every candidate of the
    #: closed loop) and 0 for the ego's own recorded future (natural windows, NGSIM). A recorded
    #: future is the ego's reaction to the traffic (it brakes because its leader brakes), so it
    #: says more about the neighbours' futures than a plan chosen without knowing them can; the
    #: flag lets one model learn both without mixing the two (`EPGMGCN.forward`'s ``plan_kind``)
    use_plan_kind: bool = False
    #: a choice where the paper is silent: how the lateral (y) component of every position and
    #: velocity that enters a layer is scaled against the longitudinal one (node features, the
    #: plan encoder's plan, the decoders' inputs). 1: both axes alike (x / 20 m, v / 10 m/s); 10:
    #: y / 2 m and v_y / 1 m/s, so that a lane (3.7 m) is an O(1) input as a 20 m gap is. With
    #: Adam every weight moves by about the learning rate per step whatever its input's size, so
    #: a tiny input is slow to learn from: an ego that changes lanes (3.7 m of a 100 m plan) and a
    #: neighbour one lane over are both small numbers at scale 1
    lateral_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("hidden", "n_blocks", "n_hops", "history_steps", "future_steps", "n_categories"):
            v, top = getattr(self, name), CONFIG_MAX[name]
            if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= top:
                raise ValueError(f"ModelConfig.{name} must be an int in [1, {top}], got {v!r}")
        if self.history_steps < 2:
            raise ValueError("ModelConfig.history_steps must be >= 2 (velocities need 2 points)")
        for name in ("dt_s", "distance_threshold_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ModelConfig.{name} must be > 0")
        if not self.lateral_scale > 0:
            raise ValueError("ModelConfig.lateral_scale must be > 0")
        if not 0 <= self.plan_beta_deg <= 180:
            raise ValueError("ModelConfig.plan_beta_deg must be in [0, 180]")
        if not self.graphs:
            raise ValueError("ModelConfig: at least one graph must be on")
        if self.use_plan_kind and not self.use_plan_guidance:
            raise ValueError("ModelConfig.use_plan_kind needs use_plan_guidance (the plan encoder reads it)")

    @property
    def graphs(self) -> tuple[str, ...]:
        """Enabled graph branches, in the paper's order."""
        on = dict(distance=self.use_distance, visibility=self.use_visibility,
                  planning=self.use_planning, category=self.use_category)
        return tuple(name for name, flag in on.items() if flag)

    @property
    def plan_dependent(self) -> bool:
        """Whether the ego plan can change the predictions of the other agents."""
        return self.use_planning or self.use_plan_guidance or self.use_plan_decoder

    @classmethod
    def ablation(cls, row: str, **overrides) -> "ModelConfig":
        """The paper's ablation row ``"A1"`` .. ``"A6"`` (A6 = the full model); ``overrides``
        set the other fields (hidden size, ...)."""
        if row not in ABLATION_ROWS:
            raise ValueError(f"unknown ablation row {row!r}; expected one of {sorted(ABLATION_ROWS)}")
        clash = set(overrides) & set(ABLATION_ROWS[row])
        if clash:
            raise ValueError(f"ablation {row} fixes {sorted(clash)}; do not override them")
        return cls(**ABLATION_ROWS[row], **overrides)

    @classmethod
    def no_plan(cls, **overrides) -> "ModelConfig":
        """The full model without any use of the ego plan (no G^P, no planning guidance)."""
        return cls(**{**overrides, "use_planning": False, "use_plan_guidance": False, "use_plan_decoder": False,
                      "use_plan_kind": False})

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown ModelConfig fields {sorted(unknown)}")
        return cls(**d)


@dataclass
class SceneContext:
    """The plan-independent part of a forward pass (see `EPGMGCN.encode_scene`).

    Shapes (B windows, N agents, T steps, C channels):
        valid (B, N, T) bool -- history_valid & agent_mask; agent_mask (B, N); category (B, N)
        positions (B, N, T, 2) [m], zeros where not valid; directions (B, N, T, 2) unit
        features (B, T, N, 5); pos0, vel0 (B, N, 2) -- at each agent's last observed step
        fused_shared (B, T, N, C) -- the plan-independent branches' share of the fusion 1x1
            conv (bias included), before the ReLU
    """

    valid: torch.Tensor
    agent_mask: torch.Tensor
    category: torch.Tensor
    positions: torch.Tensor
    directions: torch.Tensor
    features: torch.Tensor
    pos0: torch.Tensor
    vel0: torch.Tensor
    fused_shared: torch.Tensor


class EPGMGCN(nn.Module):
    """EPG-MGCN built from a `ModelConfig` (module docstring for the pipeline).

    ``forward(history, history_valid, category, agent_mask, ego_plan)``:
        history (B, N, T, 2) float [m] local frame, history_valid (B, N, T) bool,
        category (B, N) int (0 car, 1 truck, 2 motorcycle), agent_mask (B, N) bool (False =
        padding), ego_plan (B, F, 2) -> predictions (B, N, F, 2) [m];
        or ego_plan (B, K, F, 2), K candidate plans per window -> (B, K, N, F, 2).
        ``plan_kind`` (B,), optional: see `decode_plans` (only `ModelConfig.use_plan_kind` reads it).

    Counterfactual batching: with K plans, `encode_scene` runs ONCE per window and
    `decode_plans` once for all K plans together (a K axis, not a loop). Shared (computed once):
    the node features, moving directions, current positions and velocities; the distance,
    visibility and category graphs, their normalised 2-hop operators and their whole branches
    (F_dist, F_vis, F_cat); and those branches' share of the fusion 1x1 conv (the conv is linear
    in the stacked branches, so it splits exactly into a shared sum plus the F_plan term).
    Computed per plan: the planning graph (it depends on the plan's final point), the planning
    branch F_plan, its fusion term and the fusion ReLU, the plan encoder and the PGP fusion, and
    the CS-GRU encoders and decoders. A stage whose inputs do not depend on the plan runs once
    and is broadcast: without G^P the fusion is shared too, and when the config uses the plan
    nowhere (`ModelConfig.plan_dependent` false) the decoders run once, repeated K times.

    Parts: ``branches[name]`` (the blocks of each enabled graph), ``fusion`` (the 1x1 conv over
    the stacked branches), ``plan_encoder`` / ``plan_fusion`` (PGP, or None), ``decoders[g]``
    (category g's GRU encoder-decoder; a single shared one without CS-GRU). Training loss:
    `epgsim.predict.base.displacement_loss`.
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        if not isinstance(config, ModelConfig):
            raise TypeError(f"EPGMGCN needs a ModelConfig, got {type(config).__name__}")
        self.config = config
        c = config.hidden
        self.branches = nn.ModuleDict({
            name: nn.ModuleList(
                GraphConvBlock(N_FEATURES if i == 0 else c, c, config.n_hops)
                for i in range(config.n_blocks))
            for name in config.graphs
        })
        self.fusion = nn.Linear(len(config.graphs) * c, c)
        self.plan_encoder = (PlanEncoder(c, config.use_plan_kind, config.lateral_scale)
                             if config.use_plan_guidance else None)
        self.plan_fusion = nn.Linear(2 * c, c) if config.use_plan_guidance else None
        n_dec = config.n_categories if config.use_category_decoders else 1
        self.decoders = GroupedDecoders(
            [TrajectoryDecoder(c, c, config.future_steps, config.dt_s, guided=config.use_plan_decoder,
                               lateral_scale=config.lateral_scale)
             for _ in range(n_dec)])

    # -- helpers -------------------------------------------------------------------------------

    def _fusion_weight(self, name: str) -> torch.Tensor:
        """Columns of the fusion 1x1 conv that act on branch ``name``."""
        i = self.config.graphs.index(name)
        c = self.config.hidden
        return self.fusion.weight[:, i * c:(i + 1) * c]

    @staticmethod
    def _branch(blocks: nn.ModuleList, z: torch.Tensor, hops: torch.Tensor) -> torch.Tensor:
        for block in blocks:
            z = block(z, hops)
        return z

    def _check_inputs(self, history, history_valid, category, agent_mask, plans) -> None:
        cfg = self.config
        if history.dim() != 4 or history.shape[2:] != (cfg.history_steps, 2):
            raise ValueError(f"history must be (B, N, {cfg.history_steps}, 2), got {tuple(history.shape)}")
        b, n = history.shape[:2]
        if history_valid.shape != history.shape[:3]:
            raise ValueError(f"history_valid must be {tuple(history.shape[:3])}, got {tuple(history_valid.shape)}")
        for name, t in (("category", category), ("agent_mask", agent_mask)):
            if t.shape != (b, n):
                raise ValueError(f"{name} must be ({b}, {n}), got {tuple(t.shape)}")
        if plans.dim() != 4 or plans.shape[0] != b or plans.shape[2:] != (cfg.future_steps, 2):
            raise ValueError(f"ego_plan must be ({b}, {cfg.future_steps}, 2) or ({b}, K, "
                             f"{cfg.future_steps}, 2), got {tuple(plans.shape)}")

    # -- the two halves --------------------------------------------------------------------------

    def encode_scene(self, history: torch.Tensor, history_valid: torch.Tensor,
                     category: torch.Tensor, agent_mask: torch.Tensor) -> SceneContext:
        """Everything that does not depend on the ego plan (class docstring)."""
        cfg = self.config
        agent_mask = agent_mask.bool()
        category = category.long()
        valid = history_valid.bool() & agent_mask[..., None]
        pos = torch.where(valid[..., None], history, torch.zeros_like(history))

        step = pos[..., 1:, :] - pos[..., :-1, :]
        step_ok = valid[..., 1:] & valid[..., :-1]
        zeros, no = torch.zeros_like(pos[..., :1, :]), torch.zeros_like(valid[..., :1])
        bwd, bwd_ok = torch.cat([zeros, step], -2), torch.cat([no, step_ok], -1)
        fwd, fwd_ok = torch.cat([step, zeros], -2), torch.cat([step_ok, no], -1)
        vel = torch.where(bwd_ok[..., None], bwd,
                          torch.where(fwd_ok[..., None], fwd, torch.zeros_like(fwd))) / cfg.dt_s
        vmask = valid[..., None].to(pos.dtype)
        axis = pos.new_tensor([1.0, cfg.lateral_scale])  # x, y (ModelConfig.lateral_scale)
        feats = torch.cat([pos * axis / POS_SCALE_M, vel * axis / VEL_SCALE_MPS, vmask], -1) * vmask
        features = feats.transpose(1, 2)  # (B, T, N, 5)

        t = cfg.history_steps
        last = (valid * torch.arange(1, t + 1, device=pos.device)).argmax(-1)  # last valid step
        idx = last[..., None, None].expand(-1, -1, 1, 2)
        pos0 = pos.gather(2, idx)[:, :, 0]
        vel0 = vel.gather(2, idx)[:, :, 0]

        dirs = gt.moving_direction(pos, valid, cfg.dt_s, cfg.stop_speed_mps)
        adjacency = {}
        if cfg.use_distance:
            adjacency["distance"] = gt.distance_graph(pos, valid, cfg.distance_threshold_m)
        if cfg.use_visibility:
            adjacency["visibility"] = gt.visibility_graph(pos, valid, dirs)
        if cfg.use_category:
            adjacency["category"] = gt.category_graph(category, valid, pos.dtype)
        fused = self.fusion.bias
        for name, e in adjacency.items():
            f = self._branch(self.branches[name], features, gt.hop_operator(e, cfg.n_hops))
            fused = fused + f @ self._fusion_weight(name).T
        if not adjacency:  # planning is the only graph
            fused = fused.expand(features.shape[:-1] + (cfg.hidden,))
        return SceneContext(valid, agent_mask, category, pos, dirs, features, pos0, vel0, fused)

    def decode_plans(self, ctx: SceneContext, plans: torch.Tensor,
                     plan_kind: torch.Tensor | None = None) -> torch.Tensor:
        """Plan-dependent half: plans (B, K, F, 2) -> predictions (B, K, N, F, 2). ``plan_kind``
        (B,), read only with `ModelConfig.use_plan_kind`: 1 counterfactual plans, 0 the ego's
        recorded future; None = 1 (candidate plans, what a planner asks about)."""
        cfg = self.config
        b, k = plans.shape[:2]
        n = ctx.valid.shape[1]
        fused = ctx.fused_shared[:, None]  # (B, 1, T, N, C)
        if cfg.use_planning:
            e = gt.planning_graph(ctx.positions[:, None], ctx.valid[:, None], plans,
                                  ctx.directions[:, None], cfg.plan_beta_deg)  # (B, K, T, N, N)
            f = self._branch(self.branches["planning"], ctx.features[:, None],
                             gt.hop_operator(e, cfg.n_hops))
            fused = fused + f @ self._fusion_weight("planning").T
        fused = torch.relu(fused)
        if cfg.use_plan_guidance:
            kind = None
            if cfg.use_plan_kind:
                kind = (torch.ones(b, device=plans.device) if plan_kind is None
                        else plan_kind.to(plans.device).float().reshape(b))
                kind = kind[:, None].expand(b, k).reshape(b * k)
            code = self.plan_encoder(plans.reshape(b * k, cfg.future_steps, 2), kind).view(b, k, 1, 1, -1)
            w = self.plan_fusion.weight
            c = cfg.hidden
            fused = torch.relu(fused @ w[:, :c].T + code @ w[:, c:].T + self.plan_fusion.bias)
        ke = k if cfg.use_plan_decoder else fused.shape[1]  # K, or 1 when the plan is used nowhere
        fused = fused.expand(b, ke, -1, -1, -1)

        rows = fused.permute(0, 1, 3, 2, 4).reshape(b * ke * n, cfg.history_steps, cfg.hidden)
        pos0 = ctx.pos0[:, None].expand(b, ke, n, 2).reshape(-1, 2)
        vel0 = ctx.vel0[:, None].expand(b, ke, n, 2).reshape(-1, 2)
        decode = ctx.agent_mask.clone()
        decode[:, 0] = False  # the ego is not predicted
        decode = decode[:, None].expand(b, ke, n).reshape(-1)
        cat = ctx.category[:, None].expand(b, ke, n).reshape(-1)
        if len(self.decoders) == 1:
            group = torch.where(decode, 0, -1)
        else:
            bad = decode & ((cat < 0) | (cat >= len(self.decoders)))
            if bool(bad.any()):
                raise ValueError(f"category outside 0..{len(self.decoders) - 1}: "
                                 f"{sorted(set(cat[bad].tolist()))}")
            group = torch.where(decode, cat, -1)
        guide = None
        if cfg.use_plan_decoder:  # ke == K here: the plan is used
            guide = plans[:, :, None].expand(b, k, n, cfg.future_steps, 2).reshape(-1, cfg.future_steps, 2)
        out = self.decoders(rows, pos0, vel0, group, guide)
        pred = out.view(b, ke, n, cfg.future_steps, 2).expand(b, k, n, cfg.future_steps, 2)
        return torch.cat([plans[:, :, None].to(pred.dtype), pred[:, :, 1:]], dim=2)

    def forward(self, history: torch.Tensor, history_valid: torch.Tensor, category: torch.Tensor,
                agent_mask: torch.Tensor, ego_plan: torch.Tensor,
                plan_kind: torch.Tensor | None = None) -> torch.Tensor:
        single = ego_plan.dim() == 3
        plans = ego_plan[:, None] if single else ego_plan
        self._check_inputs(history, history_valid, category, agent_mask, plans)
        if plan_kind is not None and plan_kind.shape != history.shape[:1]:
            raise ValueError(f"plan_kind must be ({history.shape[0]},), got {tuple(plan_kind.shape)}")
        pred = self.decode_plans(self.encode_scene(history, history_valid, category, agent_mask), plans,
                                 plan_kind)
        return pred[:, 0] if single else pred


def warm_start(state: dict[str, torch.Tensor], base: ModelConfig, target: ModelConfig) -> dict[str, torch.Tensor]:
    """The weights of a model of config ``base`` as the starting weights of ``target``, which
    may differ from it in two epgsim extensions only, so that the new model starts with exactly
    the old one's predictions and fine-tuning learns what the change adds:

    - ``use_plan_decoder`` off -> on: every decoder cell's input weights get zero columns for
      the guide's two inputs;
    - ``lateral_scale``: every weight that reads a lateral input (the first graph block of each
      branch, its residual, the plan encoder's y channel, the decoder cells' y and v_y inputs)
      is divided by the ratio of the new scale to the old.

    Raises ValueError for any other pair of configs."""
    if not (isinstance(base, ModelConfig) and isinstance(target, ModelConfig)):
        raise ValueError(f"a warm start may add the guided decoder or change lateral_scale of an EPG-MGCN "
                         f"model, nothing else: {base} -> {target}")
    same = dataclasses.replace(target, use_plan_decoder=base.use_plan_decoder, lateral_scale=base.lateral_scale)
    if same != base or (base.use_plan_decoder and not target.use_plan_decoder):
        raise ValueError(f"a warm start may add the guided decoder or change lateral_scale, nothing else: "
                         f"{base} -> {target}")
    r = target.lateral_scale / base.lateral_scale
    out = {}
    for name, w in state.items():
        w = w.clone()
        parts = name.split(".")
        if parts[0] == "branches" and parts[2] == "0" and parts[3] in ("spatial", "residual"):
            w[:, [1, 3]] /= r  # node features: x, y, v_x, v_y, valid
        elif name == "plan_encoder.conv.weight":
            w[:, 1] /= r  # plan channels: x, y (, kind)
        elif parts[0] == "decoders" and name.endswith(".cell.weight_ih"):
            w[:, [1, 3] + ([5] if base.use_plan_decoder else [])] /= r  # p, v (, guide)
            if target.use_plan_decoder and not base.use_plan_decoder:
                w = torch.cat([w, torch.zeros(w.shape[0], 2, dtype=w.dtype)], dim=1)
        out[name] = w
    return out
