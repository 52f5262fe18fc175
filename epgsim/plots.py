"""Figures from recorded data only (never a live simulator)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from epgsim.atomic import write_bytes  # noqa: E402
from epgsim.data.tracks import Tracks  # noqa: E402


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write a PNG atomically and close the figure."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return write_bytes(path, buf.getvalue())


def time_space_diagram(tracks: Tracks, path: str | Path, n_lanes: int, title: str = "") -> Path:
    """One panel per lane: x [m] against t [s], coloured by speed; the ego in black."""
    fig, axes = plt.subplots(1, n_lanes, figsize=(3.0 * n_lanes, 4.5), sharey=True, squeeze=False)
    vmax = float(np.percentile(np.hypot(*tracks.velocity[tracks.valid].T), 99)) or 1.0
    ego_col = np.flatnonzero(tracks.ids == tracks.ego_id)
    for lane, ax in enumerate(axes[0]):
        m = tracks.valid & (tracks.lane == lane)
        tt = np.broadcast_to(tracks.t[:, None], m.shape)[m]
        speed = np.hypot(tracks.velocity[..., 0], tracks.velocity[..., 1])[m]
        sc = ax.scatter(tt, tracks.xy[..., 0][m], c=speed, s=1.0, cmap="RdYlGn", vmin=0, vmax=vmax)
        if ego_col.size:
            e = int(ego_col[0])
            me = tracks.valid[:, e] & (tracks.lane[:, e] == lane)
            ax.plot(tracks.t[me], tracks.xy[me, e, 0], "k.", ms=2, label="ego")
        ax.set_title(f"lane {lane}")
        ax.set_xlabel("t [s]")
    axes[0][0].set_ylabel("x along the road [m]")
    fig.colorbar(sc, ax=axes[0].tolist(), label="speed [m/s]")
    fig.suptitle(title or "time-space diagram")
    return save_figure(fig, path)
