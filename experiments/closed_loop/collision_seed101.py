"""The epg_mgcn selector's collision on the default scenario's seed 101 (2026-12-17), from the
closed loop's own trajectories: where and when its smallest bumper gap is, and the ego's and the
other vehicle's tracks from 52 s to 55.4 s (lateral position and speed, lane, speed along the
road) with the collisions the backend reported. Runs the closed loop of `epgsim run` (all
selectors, about a minute).

    .venv/bin/python experiments/closed_loop/collision_seed101.py > results/benchmarks/collision_seed101.txt
"""

import numpy as np

from epgsim.cli.loop_cmds import loop_predictor_loader
from epgsim.data.tracks import Tracks
from epgsim.evaluate import safety as S
from epgsim.closedloop import SELECTORS, closed_loop
from epgsim.scenario import load_scenario
from epgsim.sim.base import STEP_S
from planners.base import load_planner

SEED, SELECTOR, FROM_S, TO_S = 101, "epg_mgcn", 51.9, 55.5


def main() -> None:
    sc = load_scenario("scenarios/us101_onramp.yaml")
    res = closed_loop(sc, SEED, load_planner(sc.planner, sc), "library", loop_predictor_loader(sc), SELECTORS,
                      workers=None)
    scenes = res.trajectories[SELECTOR]
    tk = Tracks.from_scenes(scenes, STEP_S)
    e = int(np.flatnonzero(tk.ids == tk.ego_id)[0])
    others = [c for c in range(tk.n_vehicles) if c != e]
    gap = S.gap_profile(tk.xy[:, e], tk.size[e], np.swapaxes(tk.xy[:, others], 0, 1), tk.size[others],
                        tk.valid[:, others].T)
    i, t = np.unravel_index(np.argmin(gap), gap.shape)
    o = others[i]
    print(f"seed {SEED}, {SELECTOR}: smallest bumper gap {gap[i, t]:.2f} m at {tk.t[t]:.1f} s with vehicle "
          f"{tk.ids[o]}, dx {tk.xy[t, o, 0] - tk.xy[t, e, 0]:.2f} m (its centre behind the ego's when < 0)")
    print("t_s ego_y_m ego_vy_mps ego_x_m ego_lane | other_y_m other_vy_mps other_x_m other_vx_mps other_lane")
    for k in range(tk.n_frames):
        if FROM_S < tk.t[k] < TO_S:
            print(f"{tk.t[k]:.1f} {tk.xy[k, e, 1]:.2f} {tk.velocity[k, e, 1]:.2f} {tk.xy[k, e, 0]:.1f} {tk.lane[k, e]} | "
                  f"{tk.xy[k, o, 1]:.2f} {tk.velocity[k, o, 1]:.2f} {tk.xy[k, o, 0]:.1f} {tk.velocity[k, o, 0]:.2f} "
                  f"{tk.lane[k, o]}")
    print("collisions reported:", [(round(s.t, 1), s.collisions.tolist()) for s in scenes if len(s.collisions)])


if __name__ == "__main__":
    main()
