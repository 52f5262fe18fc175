"""Building blocks of EPG-MGCN: graph convolution block, plan encoder, GRU encoder-decoder.

Feature layout everywhere: (..., T, N, C) -- time, then agents, then channels -- so that the
spatial graph convolution is a plain batched matmul with (..., T, N, n_hops * N) hop operators
(`epgsim.predict.graphs_torch.hop_operator`) and the temporal 3x1 convolution is a linear map of
three neighbouring time slices.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

#: the largest sizes a model config may ask for (checked before any tensor is allocated: a
#: damaged or hostile checkpoint asking for ``hidden: 60000`` is refused, not allocated)
CONFIG_MAX = {"hidden": 512, "n_blocks": 16, "n_hops": 8, "history_steps": 100, "future_steps": 100,
              "n_categories": 16}

#: input scaling: positions [m] and velocities [m/s] are divided by these before entering a layer
POS_SCALE_M = 20.0
VEL_SCALE_MPS = 10.0


def temporal_window(y: torch.Tensor) -> torch.Tensor:
    """(..., T, N, C) -> (..., T, N, 3C): slices t-1, t, t+1 (zero padded at both ends)."""
    yp = F.pad(y, (0, 0, 0, 0, 1, 1))
    t = y.shape[-3]
    return torch.cat([yp.narrow(-3, 0, t), yp.narrow(-3, 1, t), yp.narrow(-3, 2, t)], dim=-1)


class GraphConvBlock(nn.Module):
    """Graph convolution in space, then a 3x1 convolution in time, with a residual.

    ``y = ReLU(sum_k A^k Z W_k + b)`` (the paper's ``f(norm(E^) Z W)`` with one weight per hop),
    ``out = ReLU(TemporalConv3x1(y) + R(Z))``. No normalisation layer: BatchNorm statistics would
    mix padded agents and other windows of the batch into a window's prediction (breaking the
    padding and K-plan equalities in training mode), and two blocks on O(1) inputs train fine.

    Shapes: z (..., T, N, c_in), hops (..., T, N, n_hops * N) -> (..., T, N, c_out). Leading
    dimensions broadcast, e.g. z (B, 1, T, N, c) with hops (B, K, T, N, n_hops * N).
    """

    def __init__(self, c_in: int, c_out: int, n_hops: int):
        super().__init__()
        self.c_out, self.n_hops = c_out, n_hops
        self.spatial = nn.Linear(c_in, n_hops * c_out, bias=False)
        self.spatial_bias = nn.Parameter(torch.zeros(c_out))
        self.temporal = nn.Linear(3 * c_out, c_out)
        self.residual = nn.Linear(c_in, c_out, bias=False) if c_in != c_out else None

    def forward(self, z: torch.Tensor, hops: torch.Tensor) -> torch.Tensor:
        *lead, t, n, _ = z.shape
        y = self.spatial(z).view(*lead, t, n, self.n_hops, self.c_out)
        y = y.transpose(-3, -2).reshape(*lead, t, self.n_hops * n, self.c_out)
        y = torch.relu(hops @ y + self.spatial_bias)
        y = self.temporal(temporal_window(y))
        return torch.relu(y + (z if self.residual is None else self.residual(z)))


class PlanEncoder(nn.Module):
    """Planning-guided prediction, first half: ego plan (2 x F) -> 1-D conv (kernel 3) -> ReLU
    -> GRU -> last hidden state (C).

    With ``with_kind`` (`ModelConfig.use_plan_kind`, an epgsim extension) the conv reads a third
    input channel, constant along the plan: 1 where the ego future is a counterfactual plan, 0
    where it is the ego's own recorded future.

    Shapes: plans (M, F, 2) [m] local frame, kind (M,) in {0, 1} (``with_kind`` only) -> (M, C)."""

    def __init__(self, hidden: int, with_kind: bool = False, lateral_scale: float = 1.0):
        super().__init__()
        self.with_kind, self.lateral_scale = with_kind, lateral_scale
        self.conv = nn.Conv1d(3 if with_kind else 2, hidden, kernel_size=3, padding=1)
        self.gru = nn.GRU(hidden, hidden, batch_first=True)

    def forward(self, plans: torch.Tensor, kind: torch.Tensor | None = None) -> torch.Tensor:
        x = plans * plans.new_tensor([1.0, self.lateral_scale]) / POS_SCALE_M
        if self.with_kind:
            if kind is None or kind.shape != plans.shape[:1]:
                raise ValueError(f"PlanEncoder with_kind needs kind ({plans.shape[0]},)")
            x = torch.cat([x, kind.to(x.dtype)[:, None, None].expand(-1, x.shape[1], 1)], -1)
        x = torch.relu(self.conv(x.transpose(1, 2)))
        _, h = self.gru(x.transpose(1, 2))
        return h[0]


class TrajectoryDecoder(nn.Module):
    """One GRU encoder-decoder (the paper's CS-GRU has one per category).

    Encoder: GRU over the agent's fused features F_in (T_obs x C) -> hidden h. Decoder: a GRU
    cell started from h whose first input is the agent's current position and velocity; each
    step's output is fed back as the next input, for F steps.

    Output (a choice; the paper does not say): the head gives, per future step k, a velocity
    CORRECTION to the agent's last observed velocity, ``v_k = v_0 + 10 m/s * head(h_k)``, and
    positions are integrated, ``p_k = p_{k-1} + v_k dt``. Displacements rather than absolute
    positions because the motion, not the place, is what generalises across the local frame
    (absolute targets would make the head learn every agent's offset from the ego); as a
    correction to constant velocity so that the untrained network already is the CV baseline
    (head initialised near zero), which makes short training runs meaningful and keeps
    long-horizon errors from starting at random speeds. The decoder input carries the
    absolute local position (so that lane / ego-relative position can shape the rollout).

    Guided (``guided=True``, `ModelConfig.use_plan_decoder`; an epgsim extension, not in the
    paper): each decoder step also reads where the ego's plan puts the ego at that step,
    relative to the agent's present predicted position, ``(plan_k - p_{k-1}) / 20 m``, so that
    a follower's rollout can react to the time course of the plan (the gap it will have) rather
    than only to one code of the whole plan.

    Shapes: feats (R, T, C), pos0 (R, 2) [m], vel0 (R, 2) [m/s], guide (R, F, 2) [m] (guided
    only) -> (R, F, 2) [m].
    """

    def __init__(self, c_in: int, hidden: int, future_steps: int, dt_s: float, guided: bool = False,
                 lateral_scale: float = 1.0):
        super().__init__()
        self.future_steps, self.dt_s, self.guided = future_steps, dt_s, guided
        self.lateral_scale = lateral_scale  # `ModelConfig.lateral_scale`: y inputs x this
        self.encoder = nn.GRU(c_in, hidden, batch_first=True)
        self.cell = nn.GRUCell(6 if guided else 4, hidden)
        self.head = nn.Linear(hidden, 2)
        with torch.no_grad():
            self.head.weight.mul_(0.1)
            self.head.bias.zero_()

    def forward(self, feats: torch.Tensor, pos0: torch.Tensor, vel0: torch.Tensor,
                guide: torch.Tensor | None = None) -> torch.Tensor:
        _, h = self.encoder(feats)
        h = h[0]
        p, v = pos0, vel0
        axis = pos0.new_tensor([1.0, self.lateral_scale])
        out = []
        for k in range(self.future_steps):
            x = [p * axis / POS_SCALE_M, v * axis / VEL_SCALE_MPS]
            if self.guided:
                x.append((guide[:, k] - p) * axis / POS_SCALE_M)
            h = self.cell(torch.cat(x, dim=-1), h)
            v = vel0 + VEL_SCALE_MPS * self.head(h)
            p = p + v * self.dt_s
            out.append(p)
        return torch.stack(out, dim=1)


def _gru_update(gi: torch.Tensor, gh: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """PyTorch's GRU equations (gate order r, z, n) from precomputed input / hidden gates:
    ``r, z = sigmoid(gi_rz + gh_rz)``, ``n = tanh(gi_n + r * gh_n)``, ``h' = (1 - z) n + z h``
    (written with few fused ops: on a CPU each op costs a few microseconds of overhead)."""
    k = h.shape[-1]
    # split, not slices: a slice's backward writes into a zero-filled copy of the whole input
    gi_rz, gi_n = gi.split([2 * k, k], -1)
    gh_rz, gh_n = gh.split([2 * k, k], -1)
    r, z = torch.sigmoid(gi_rz + gh_rz).split(k, -1)
    n = torch.tanh(torch.addcmul(gi_n, r, gh_n))
    return torch.lerp(n, h, z)


class GroupedDecoders(nn.Module):
    """Runs several `TrajectoryDecoder` s (one per category) in ONE rollout.

    Each decoder keeps its own parameters (``decoders[g]`` is category g's CS-GRU and its own
    `TrajectoryDecoder.forward` gives the same result); for speed their weights are stacked at
    call time and the rows are gathered into chunks of M rows, each chunk of one category (its
    weights gathered per chunk; a category's last chunk padded with dummy rows that are dropped
    again), so that every GRU step is one batched matmul for all categories instead of one
    small call per category. On a CPU this Python/op overhead, not arithmetic, is what costs
    (16 encoder and 25 decoder steps); chunks rather than one block per category padded to the
    largest, because in traffic the cars outnumber the rest about 10 to 1.

    Shapes: rows (R, T, C), pos0 / vel0 (R, 2), group (R,) long -- the decoder of each row, -1
    for rows not to decode (they come out as zeros) -> (R, F, 2).
    """

    #: the chunks' size (`forward`): total rows / TARGET_CHUNKS, at least MIN_CHUNK_ROWS, so there
    #: are at most TARGET_CHUNKS + (number of categories) chunks; below 256 rows (a predictor's
    #: call: K plans x N agents) the size is simply 8
    TARGET_CHUNKS = 32
    MIN_CHUNK_ROWS = 8

    def __init__(self, decoders: list[TrajectoryDecoder]):
        super().__init__()
        self.members = nn.ModuleList(decoders)

    def __len__(self) -> int:
        return len(self.members)

    def __getitem__(self, g: int) -> TrajectoryDecoder:
        return self.members[g]

    def _stacked(self):
        ds = self.members
        enc = [d.encoder for d in ds]
        cell = [d.cell for d in ds]
        st = torch.stack
        return dict(
            e_wih=st([m.weight_ih_l0 for m in enc]).transpose(1, 2),  # (G categories, channels, 3H)
            e_bih=st([m.bias_ih_l0 for m in enc])[:, None],  # (G, 1, 3H)
            e_whh=st([m.weight_hh_l0 for m in enc]).transpose(1, 2),  # (G, H, 3H)
            e_bhh=st([m.bias_hh_l0 for m in enc])[:, None],  # (G, 1, 3H)
            c_wih=st([m.weight_ih for m in cell]).transpose(1, 2),
            c_bih=st([m.bias_ih for m in cell])[:, None],
            c_whh=st([m.weight_hh for m in cell]).transpose(1, 2),
            c_bhh=st([m.bias_hh for m in cell])[:, None],
            h_w=st([d.head.weight for d in ds]).transpose(1, 2),  # (G, H, 2)
            h_b=st([d.head.bias for d in ds])[:, None],  # (G, 1, 2)
        )

    def forward(self, rows: torch.Tensor, pos0: torch.Tensor, vel0: torch.Tensor,
                group: torch.Tensor, guide: torch.Tensor | None = None) -> torch.Tensor:
        first = self.members[0]
        n_steps, dt = first.future_steps, first.dt_s
        out = rows.new_zeros(rows.shape[0], n_steps, 2)
        members = [(group == g).nonzero(as_tuple=True)[0] for g in range(len(self.members))]
        total = sum(int(idx.numel()) for idx in members)
        if total == 0:
            return out
        # rows in chunks of `size`, each chunk of one category (the last of a category padded
        # with dummy rows, dropped again): chunk c runs with its category's weights, so a step
        # is still one batched matmul, and the padding is < size rows per category instead of
        # every category padded to the largest (cars: ~90% of the rows of a real scene). C
        # chunks of M rows below: C takes the place of a category axis in every shape
        size = max(self.MIN_CHUNK_ROWS, -(-total // self.TARGET_CHUNKS))
        gathers, keeps, owner = [], [], []
        for cat, idx in enumerate(members):
            n_chunks = -(-int(idx.numel()) // size)
            if n_chunks == 0:
                continue
            padded = idx.new_zeros(n_chunks * size)
            padded[:idx.numel()] = idx
            ok = torch.zeros(n_chunks * size, dtype=torch.bool, device=rows.device)
            ok[:idx.numel()] = True
            gathers.append(padded.view(n_chunks, size))
            keeps.append(ok.view(n_chunks, size))
            owner += [cat] * n_chunks
        gather, keep = torch.cat(gathers), torch.cat(keeps)  # (C, M): C chunks of M = size rows
        owner = torch.tensor(owner, device=rows.device)
        m = size
        w = {name: t[owner] for name, t in self._stacked().items()}  # each chunk's category's weights
        x, p0, v0 = rows[gather], pos0[gather], vel0[gather]  # (C, M, T, channels), (C, M, 2)
        guided = first.guided
        if guided:
            gd = guide[gather]  # (C, M, F, 2)

        # input gates of every step at once, as one (C, T M, channels) @ (C, channels, 3H)
        # product: a 4-D matmul against (C, 1, channels, 3H) weights would first copy the
        # weights M times
        n_chunks, t = x.shape[0], x.shape[2]
        gi = torch.baddbmm(w["e_bih"], x.transpose(1, 2).reshape(n_chunks, t * m, -1),
                           w["e_wih"]).view(n_chunks, t, m, -1)
        h = x.new_zeros(n_chunks, m, w["e_whh"].shape[1])
        # unbind, not gi[:, t]: each indexing's backward would zero-fill a copy of all of gi
        for gi_t in gi.unbind(1):
            h = _gru_update(gi_t, torch.baddbmm(w["e_bhh"], h, w["e_whh"]), h)
        # Decoder step as ONE matmul: [p, v, h] @ W -> (pre-activation r|z, input part of n,
        # hidden part of n), with the input scaling and the head's 10 m/s folded into the
        # stacked weights (the same maths as `TrajectoryDecoder.forward`, fewer ops).
        hid = h.shape[-1]
        ls = first.lateral_scale  # every member has the model's one lateral scale
        scale = torch.tensor([1 / POS_SCALE_M, ls / POS_SCALE_M, 1 / VEL_SCALE_MPS, ls / VEL_SCALE_MPS]
                             + [1 / POS_SCALE_M, ls / POS_SCALE_M] * guided,
                             dtype=x.dtype, device=x.device)[:, None]
        w_x, w_h = w["c_wih"] * scale, w["c_whh"]  # (C, 4, 3H), (C, H, 3H)
        zeros_x = w_x.new_zeros(w_x.shape[0], w_x.shape[1], hid)
        zeros_h = w_h.new_zeros(w_h.shape[0], hid, hid)
        w_step = torch.cat([
            torch.cat([w_x[..., :2 * hid], w_x[..., 2 * hid:], zeros_x], -1),
            torch.cat([w_h[..., :2 * hid], zeros_h, w_h[..., 2 * hid:]], -1),
        ], 1)  # (C, 4 + H, 4H); (C, 6 + H, 4H) guided
        b_i, b_h = w["c_bih"], w["c_bhh"]
        b_step = torch.cat([b_i[..., :2 * hid] + b_h[..., :2 * hid], b_i[..., 2 * hid:],
                            b_h[..., 2 * hid:]], -1)
        h_w, v_b = w["h_w"] * VEL_SCALE_MPS, v0 + VEL_SCALE_MPS * w["h_b"]
        p, v = p0, v0
        traj = []
        guide_k = gd.unbind(2) if guided else None
        for k in range(n_steps):
            inp = [p, v, guide_k[k] - p, h] if guided else [p, v, h]
            g_rz, g_ni, g_nh = torch.baddbmm(b_step, torch.cat(inp, dim=-1), w_step).split([2 * hid, hid, hid], -1)
            r, z = torch.sigmoid(g_rz).split(hid, -1)
            n = torch.tanh(torch.addcmul(g_ni, r, g_nh))
            h = torch.lerp(n, h, z)
            v = torch.baddbmm(v_b, h, h_w)  # v0 + 10 m/s * head(h)
            p = torch.add(p, v, alpha=dt)
            traj.append(p)
        traj = torch.stack(traj, dim=2)  # (C, M, F, 2)
        return out.index_copy(0, gather[keep], traj[keep])
