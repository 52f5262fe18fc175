"""Realism: synthetic traffic against real NGSIM traffic, measured the same way on both sides.

Both sides are reduced to windows (`epgsim.data.windows`) and every quantity is computed from
the windows' positions at 5 Hz, so a simulator's exact speeds and NGSIM's smoothed ones meet
on equal terms:

- speed [m/s]: |displacement| over the last 0.2 s of history, every agent with both points;
- acceleration [m/s^2]: change of that speed over the last two steps (longitudinal);
- lateral_speed [m/s]: |dy/dt| over the last step;
- space_headway [m]: front-to-front distance to the nearest agent ahead in the same lane, at the
  current frame (NGSIM's definition), pairs within the window;
- time_headway [s]: space headway / follower speed, for followers faster than 1 m/s;
- lane_change_rate [1/km]: per agent with at least 40 m driven over its 8 s in the window, lane
  changes per km (lanes from the lateral position and the lane width, with 0.5 m hysteresis);
- predictability: constant-velocity ADE and FDE at 5 s over agents with a full future and the
  last two history points (velocity of the last step held).

Distances are 1-D Wasserstein distances (the area between the two empirical CDFs).
"""

from __future__ import annotations

import numpy as np

from epgsim.core import STEP_S
from epgsim.data.windows import Window, stack_windows

QUANTITIES = ("speed", "acceleration", "time_headway", "space_headway", "lane_change_rate", "lateral_speed")
UNITS = {"speed": "m/s", "acceleration": "m/s^2", "time_headway": "s", "space_headway": "m",
         "lane_change_rate": "1/km", "lateral_speed": "m/s"}


def wasserstein_1d(a: np.ndarray, b: np.ndarray) -> float:
    """W1 between two empirical distributions (integral of |F_a - F_b|)."""
    a, b = np.sort(np.asarray(a, float)), np.sort(np.asarray(b, float))
    if a.size == 0 or b.size == 0:
        return float("nan")
    grid = np.concatenate([a, b])
    grid.sort()
    fa = np.searchsorted(a, grid[:-1], side="right") / a.size
    fb = np.searchsorted(b, grid[:-1], side="right") / b.size
    return float(np.sum(np.abs(fa - fb) * np.diff(grid)))


def traffic_samples(windows: list[Window], lane_width_m: float, batch: int = 4096) -> dict[str, np.ndarray]:
    """Per-quantity samples (module docstring) from windows."""
    out: dict[str, list[np.ndarray]] = {q: [] for q in QUANTITIES}
    out["cv_ade"], out["cv_fde5"] = [], []
    for i in range(0, len(windows), batch):
        _accumulate(stack_windows(windows[i:i + batch]), lane_width_m, out)
    return {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in out.items()}


def _accumulate(b: dict, lane_width_m: float, out: dict) -> None:
    h, hv = b["history"].astype(float), b["history_valid"]
    f, fv = b["future"].astype(float), b["future_valid"]
    agent = b["agent_mask"]
    ok2 = agent & hv[..., -1] & hv[..., -2]
    d1 = (h[..., -1, :] - h[..., -2, :]) / STEP_S
    speed = np.hypot(d1[..., 0], d1[..., 1])
    out["speed"].append(speed[ok2])
    out["lateral_speed"].append(np.abs(d1[..., 1])[ok2])
    ok3 = ok2 & hv[..., -3]
    d0 = (h[..., -2, :] - h[..., -3, :]) / STEP_S
    out["acceleration"].append(((d1[..., 0] - d0[..., 0]) / STEP_S)[ok3])

    # headways at the current frame, same lane, front to front
    x = h[..., -1, 0] + b["size"][..., 0] / 2.0
    lane = b["lane"]
    B, N = x.shape
    valid = agent & hv[..., -1] & (lane >= 0)
    dx = x[:, None, :] - x[:, :, None]  # [b, follower i, leader j]
    same = valid[:, :, None] & valid[:, None, :] & (lane[:, :, None] == lane[:, None, :]) & (dx > 0)
    dx = np.where(same, dx, np.inf)
    gap = dx.min(axis=2)
    has = np.isfinite(gap)
    out["space_headway"].append(gap[has])
    fast = has & ok2 & (speed > 1.0)
    out["time_headway"].append((gap / np.maximum(speed, 1e-6))[fast])

    # lane changes over the agent's whole 41-frame span
    y_world = np.concatenate([h[..., 1], f[..., 1]], axis=-1) + b["origin"][:, None, None, 1]
    x_all = np.concatenate([h[..., 0], f[..., 0]], axis=-1)
    v_all = np.concatenate([hv, fv], axis=-1)
    full = agent & v_all.all(axis=-1)
    changes = lane_changes(y_world, lane_width_m)
    dist_km = (x_all[..., -1] - x_all[..., 0]) / 1000.0
    moving = full & (dist_km > 0.04)
    out["lane_change_rate"].append((changes / np.maximum(dist_km, 1e-9))[moving])

    # constant velocity over 5 s
    okf = ok2 & fv.all(axis=-1)
    steps = np.arange(1, f.shape[-2] + 1)[:, None] * STEP_S
    pred = h[..., -1, None, :] + d1[..., None, :] * steps
    err = np.linalg.norm(pred - f, axis=-1)
    out["cv_ade"].append(err.mean(axis=-1)[okf])
    out["cv_fde5"].append(err[..., -1][okf])


def lane_changes(y: np.ndarray, lane_width_m: float, margin_m: float = 0.5) -> np.ndarray:
    """Lane changes along the last axis of lateral positions ``y`` [m], with hysteresis: the
    lane switches only once the centre is ``margin_m`` inside another lane, so that a vehicle
    weaving on a boundary (or NGSIM's position noise) does not count."""
    rel = y / lane_width_m
    lane = np.floor(rel[..., 0])
    count = np.zeros(lane.shape)
    m = margin_m / lane_width_m
    for k in range(1, y.shape[-1]):
        r = rel[..., k]
        new = np.floor(r)
        inside = (r - new >= m) & (new + 1 - r >= m)
        switch = inside & (new != lane)
        count += switch
        lane = np.where(switch, new, lane)
    return count


def compare(synthetic: dict[str, np.ndarray], real: dict[str, np.ndarray]) -> dict:
    """The realism report: W1 per quantity, summaries of both sides, predictability."""
    report = {"wasserstein": {}, "units": UNITS, "synthetic": {}, "real": {}, "samples": {}}
    for q in QUANTITIES:
        report["wasserstein"][q] = wasserstein_1d(synthetic[q], real[q])
        for side, d in (("synthetic", synthetic), ("real", real)):
            v = d[q]
            report[side][q] = {"mean": float(np.mean(v)) if v.size else float("nan"),
                               "median": float(np.median(v)) if v.size else float("nan")}
        report["samples"][q] = {"synthetic": int(synthetic[q].size), "real": int(real[q].size)}
    report["predictability"] = {
        "cv_ade": {"synthetic": float(np.mean(synthetic["cv_ade"])), "real": float(np.mean(real["cv_ade"]))},
        "cv_fde5": {"synthetic": float(np.mean(synthetic["cv_fde5"])), "real": float(np.mean(real["cv_fde5"]))},
        "agents": {"synthetic": int(synthetic["cv_ade"].size), "real": int(real["cv_ade"].size)},
    }
    return report


def plot_distributions(synthetic: dict, real: dict, path, title: str = "", synthetic_label: str = "synthetic",
                       reference_label: str = "reference") -> None:
    """One histogram (density) per quantity of both sides, values outside the shown range
    counted at its edges; ``reference_label`` names the real data (e.g. its folder), so the
    figure says what it was compared against."""
    from epgsim.plots import plt, save_figure

    fig, axes = plt.subplots(2, 3, figsize=(13, 7.4))
    clip = {"speed": (0, 35), "acceleration": (-4, 4), "time_headway": (0, 6), "space_headway": (0, 80),
            "lane_change_rate": (0, 20), "lateral_speed": (0, 1.5)}
    for ax, q in zip(axes.flat, QUANTITIES):
        lo, hi = clip[q]
        bins = np.linspace(lo, hi, 40)
        for d, label, color in ((real, f"{reference_label} (real, n = {real[q].size})", "k"),
                                (synthetic, f"{synthetic_label} (n = {synthetic[q].size})", "tab:orange")):
            ax.hist(np.clip(d[q], lo, hi), bins=bins, density=True, histtype="step", lw=1.6, color=color, label=label)
        ax.set_xlabel(f"{q.replace('_', ' ')} [{UNITS[q]}] (clipped to {lo:g} ... {hi:g})")
        ax.set_ylabel(f"density [1/({UNITS[q]})]")
        ax.legend(fontsize=7)
    fig.suptitle(title or f"{synthetic_label} against {reference_label}: distributions of the windows' agents")
    fig.tight_layout()
    save_figure(fig, path)


def untuned(s):
    """The untuned default of a scenario: same road and ego, but the schema's default driver
    behaviour, the preset's demand and no bottleneck (what one gets before any tuning)."""
    from epgsim.scenario import Behaviour

    road = s.road.model_copy(update={"bottleneck": None})
    traffic = s.traffic.model_copy(update={"behaviour": Behaviour(), "demand_vph_per_lane": None})
    return s.model_copy(update={"road": road, "traffic": traffic, "name": s.name + "_untuned"})


def scenario_windows(s, episodes: int, seed: int, radius_m: float = 150.0, stride: int = 5,
                     progress: bool = False) -> list[Window]:
    """Natural windows of the vehicles within ``radius_m`` of the ego, over ``episodes``
    `simulate`-like runs (ego keeping lane and speed) of the scenario's duration."""
    from epgsim.data.windows import cut_windows
    from epgsim.simulate import run_keep

    out: list[Window] = []
    for i in range(episodes):
        tk = run_keep(s, s.duration_s, seed + i, progress=progress).tracks
        e = int(np.flatnonzero(tk.ids == tk.ego_id)[0])
        mid = tk.n_frames // 2
        near = tk.valid[mid] & (np.abs(tk.xy[mid, :, 0] - tk.xy[mid, e, 0]) <= radius_m)
        out += cut_windows(tk, ego_ids=tk.ids[near], stride=stride, scene_id=f"{s.name}/{seed + i}", source=s.backend,
                           longitudinal_m=s.neighbourhood.longitudinal_m, adjacent_lanes=s.neighbourhood.adjacent_lanes)
    return out


def format_table(reports: dict[str, dict], markdown: bool = False) -> str:
    """Side-by-side table of Wasserstein distances and predictability."""
    labels = list(reports)
    rows = [(f"W1 {q} [{UNITS[q]}]", [reports[k]["wasserstein"][q] for k in labels]) for q in QUANTITIES]
    first = reports[labels[0]]["predictability"]
    rows.append(("CV ADE synthetic [m]", [reports[k]["predictability"]["cv_ade"]["synthetic"] for k in labels]))
    rows.append(("CV FDE@5s synthetic [m]", [reports[k]["predictability"]["cv_fde5"]["synthetic"] for k in labels]))
    rows.append(("CV ADE real [m]", [first["cv_ade"]["real"]] * len(labels)))
    rows.append(("CV FDE@5s real [m]", [first["cv_fde5"]["real"]] * len(labels)))
    if markdown:
        lines = ["| quantity | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
        lines += [f"| {name} | " + " | ".join(f"{v:.3f}" for v in vals) + " |" for name, vals in rows]
        return "\n".join(lines)
    lines = [f"{'quantity':<28}" + "".join(f"{k:>14}" for k in labels)]
    lines += [f"{name:<28}" + "".join(f"{v:>14.3f}" for v in vals) for name, vals in rows]
    return "\n".join(lines)
