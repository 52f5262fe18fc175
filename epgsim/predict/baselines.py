"""The paper's simple baselines (Sec. V-B): constant velocity with a Kalman filter (CV) and the
vanilla LSTM encoder-decoder (V-LSTM). Neither looks at other agents or at the ego plan.

`constant_velocity_kalman` is pure numpy. `VLSTM` is a torch module with the forward signature
of `epgsim.predict.model.EPGMGCN` so that `epgsim.predict.base.TorchPredictor`, the training
code and `epgsim.predict.checkpoint` treat both alike.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from epgsim.core import N_FUTURE, N_HISTORY, STEP_S
from epgsim.predict.layers import CONFIG_MAX, POS_SCALE_M, VEL_SCALE_MPS

#: CV filter defaults: white-noise acceleration [m/s^2] and position noise [m] (1 sigma)
CV_ACCEL_NOISE_MPS2 = 1.0
CV_POS_NOISE_M = 0.3


def constant_velocity_kalman(history: np.ndarray, history_valid: np.ndarray, future_steps: int = N_FUTURE,
                             dt_s: float = STEP_S, accel_noise_mps2: float = CV_ACCEL_NOISE_MPS2,
                             pos_noise_m: float = CV_POS_NOISE_M) -> np.ndarray:
    """Constant-velocity Kalman filter over each agent's history, then CV extrapolation.

    Shapes: history (..., N, T, 2) [m], history_valid (..., N, T) -> (..., N, future_steps, 2).

    Per axis (x and y are independent under this model) the state is (position, velocity) with
    a white-noise-acceleration process ``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``,
    ``q = accel_noise^2``, and position measurements of variance ``pos_noise^2``. The filter is
    started at an agent's SECOND observed point (two-point start: velocity = finite difference,
    the covariance that this difference implies), so a noise-free constant-velocity history is
    reproduced exactly (all later innovations are zero); missing steps are bridged by
    prediction. An agent observed once stays where it was seen (velocity 0); one never
    observed stays at the origin (its output is meaningless and should be masked).
    """
    p_hist = np.asarray(history, float)
    valid = np.asarray(history_valid, bool)
    lead, t_obs = p_hist.shape[:-2], p_hist.shape[-2]
    # one scalar series per (agent, axis): z (M, T), obs (M, T)
    z = np.moveaxis(p_hist, -1, -2).reshape(-1, t_obs)
    obs = np.repeat(valid.reshape(-1, 1, t_obs), 2, axis=1).reshape(-1, t_obs)
    m = z.shape[0]
    q, r, dt = accel_noise_mps2 ** 2, pos_noise_m ** 2, dt_s
    q11, q12, q22 = q * dt ** 3 / 3, q * dt ** 2 / 2, q * dt
    pos, vel = np.zeros(m), np.zeros(m)
    c11, c12, c22 = np.zeros(m), np.zeros(m), np.zeros(m)  # state covariance
    started = np.zeros(m, bool)
    seen = np.zeros(m, bool)
    first_z, first_t = np.zeros(m), np.zeros(m)
    for t in range(t_obs):
        o = obs[:, t]
        # predict the started filters one step
        pos = np.where(started, pos + dt * vel, pos)
        n11 = c11 + 2 * dt * c12 + dt * dt * c22 + q11
        n12 = c12 + dt * c22 + q12
        n22 = c22 + q22
        c11, c12, c22 = (np.where(started, a, b) for a, b in ((n11, c11), (n12, c12), (n22, c22)))
        # update the started filters that see a point
        upd = started & o
        s = c11 + r
        k1, k2 = c11 / s, c12 / s
        innov = z[:, t] - pos
        pos = np.where(upd, pos + k1 * innov, pos)
        vel = np.where(upd, vel + k2 * innov, vel)
        u11, u12, u22 = (1 - k1) * c11, (1 - k1) * c12, c22 - k2 * c12
        c11, c12, c22 = (np.where(upd, a, b) for a, b in ((u11, c11), (u12, c12), (u22, c22)))
        # two-point start at the second observed point
        start = o & seen & ~started
        gap = np.maximum(t - first_t, 1) * dt
        pos = np.where(start, z[:, t], pos)
        vel = np.where(start, (z[:, t] - first_z) / gap, vel)
        c11 = np.where(start, r, c11)
        c12 = np.where(start, r / gap, c12)
        c22 = np.where(start, 2 * r / gap ** 2, c22)
        started |= start
        first = o & ~seen
        first_z = np.where(first, z[:, t], first_z)
        first_t = np.where(first, t, first_t)
        seen |= first
    pos = np.where(started, pos, np.where(seen, first_z, 0.0))
    vel = np.where(started, vel, 0.0)
    steps = np.arange(1, future_steps + 1) * dt
    fut = pos[:, None] + vel[:, None] * steps  # (M, F)
    return np.moveaxis(fut.reshape(*lead, 2, future_steps), -2, -1)


@dataclass(frozen=True)
class VLSTMConfig:
    """V-LSTM: hidden size and horizons (no interaction, no plan)."""

    hidden: int = 64
    history_steps: int = N_HISTORY
    future_steps: int = N_FUTURE
    dt_s: float = STEP_S

    def __post_init__(self) -> None:
        for name in ("hidden", "history_steps", "future_steps"):
            v, top = getattr(self, name), CONFIG_MAX[name]
            if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= top:
                raise ValueError(f"VLSTMConfig.{name} must be an int in [1, {top}], got {v!r}")
        if not self.dt_s > 0:
            raise ValueError("VLSTMConfig.dt_s must be > 0")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "VLSTMConfig":
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown VLSTMConfig fields {sorted(unknown)}")
        return cls(**d)


class VLSTM(nn.Module):
    """Vanilla LSTM encoder-decoder, one agent at a time (paper's V-LSTM baseline).

    Same forward signature and output convention as `EPGMGCN` (ego row = the plan, padded
    agents zero, plan otherwise ignored). Inputs per agent and step: position relative to the
    agent's OWN current position / 20 m, velocity / 10 m/s, valid -- with no interaction there is
    nothing to relate to, so the agent's own frame makes the model translation invariant.
    Output: like `TrajectoryDecoder`, a velocity correction to the last observed velocity,
    integrated to positions.
    """

    def __init__(self, config: VLSTMConfig):
        super().__init__()
        if not isinstance(config, VLSTMConfig):
            raise TypeError(f"VLSTM needs a VLSTMConfig, got {type(config).__name__}")
        self.config = config
        h = config.hidden
        self.encoder = nn.LSTM(5, h, batch_first=True)
        self.cell = nn.LSTMCell(4, h)
        self.head = nn.Linear(h, 2)
        with torch.no_grad():
            self.head.weight.mul_(0.1)
            self.head.bias.zero_()

    def forward(self, history: torch.Tensor, history_valid: torch.Tensor, category: torch.Tensor,
                agent_mask: torch.Tensor, ego_plan: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        single = ego_plan.dim() == 3
        plans = ego_plan[:, None] if single else ego_plan
        b, n, t, _ = history.shape
        if t != cfg.history_steps or plans.shape[-2:] != (cfg.future_steps, 2):
            raise ValueError(f"history must be (B, N, {cfg.history_steps}, 2) and plans "
                             f"(B, [K,] {cfg.future_steps}, 2)")
        valid = history_valid.bool() & agent_mask.bool()[..., None]
        pos = torch.where(valid[..., None], history, torch.zeros_like(history))
        step = pos[..., 1:, :] - pos[..., :-1, :]
        ok = valid[..., 1:] & valid[..., :-1]
        zeros, no = torch.zeros_like(pos[..., :1, :]), torch.zeros_like(valid[..., :1])
        bwd, bwd_ok = torch.cat([zeros, step], -2), torch.cat([no, ok], -1)
        fwd, fwd_ok = torch.cat([step, zeros], -2), torch.cat([ok, no], -1)
        vel = torch.where(bwd_ok[..., None], bwd,
                          torch.where(fwd_ok[..., None], fwd, torch.zeros_like(fwd))) / cfg.dt_s
        last = (valid * torch.arange(1, t + 1, device=pos.device)).argmax(-1)
        idx = last[..., None, None].expand(-1, -1, 1, 2)
        pos0, vel0 = pos.gather(2, idx)[:, :, 0], vel.gather(2, idx)[:, :, 0]
        vm = valid[..., None].to(pos.dtype)
        feats = torch.cat([(pos - pos0[:, :, None]) / POS_SCALE_M, vel / VEL_SCALE_MPS, vm], -1) * vm

        decode = agent_mask.bool().clone()
        decode[:, 0] = False
        sel = decode.reshape(-1).nonzero(as_tuple=True)[0]
        out = pos.new_zeros(b * n, cfg.future_steps, 2)
        if sel.numel():
            x = feats.reshape(b * n, t, 5)[sel]
            p0, v0 = pos0.reshape(-1, 2)[sel], vel0.reshape(-1, 2)[sel]
            _, (hh, cc) = self.encoder(x)
            hh, cc = hh[0], cc[0]
            rel, v = torch.zeros_like(p0), v0
            traj = []
            for _ in range(cfg.future_steps):
                hh, cc = self.cell(torch.cat([rel / POS_SCALE_M, v / VEL_SCALE_MPS], -1), (hh, cc))
                v = v0 + VEL_SCALE_MPS * self.head(hh)
                rel = rel + v * cfg.dt_s
                traj.append(p0 + rel)
            out = out.index_copy(0, sel, torch.stack(traj, 1))
        k = plans.shape[1]
        pred = out.view(b, 1, n, cfg.future_steps, 2).expand(b, k, n, cfg.future_steps, 2)
        pred = torch.cat([plans[:, :, None].to(pred.dtype), pred[:, :, 1:]], dim=2)
        return pred[:, 0] if single else pred
