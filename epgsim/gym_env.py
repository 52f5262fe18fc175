"""`epgsim/PlanSelect-v0`: plan selection as a gymnasium environment (registered on ``import epgsim``).

    import gymnasium, epgsim
    env = gymnasium.make("epgsim/PlanSelect-v0", scenario="scenarios/us101_onramp.yaml")

One episode is one closed loop of the scenario on its backend (SUMO or highway-env), as `epgsim
run` plays it (`epgsim.closedloop.run_backend`), with one agent choosing the plans:

- **action**: ``Discrete(K)``, an index into the scenario's candidate plans (the planner's
  proposals, in their order: `plan_names`);
- **observation**: ``Box(-500, 500, (MAX_AGENTS, 16, 3), float32)``: the ego-centred window the
  predictor sees (`epgsim.closedloop.step.current_window`): agent 0 is the ego, then its
  neighbours (within +/-27.43 m and one lane); for each, 16 history points (3 s at 5 Hz) of
  (x, y) [m] in the ego's frame at the last point (x along the road), and a third channel 1.0
  where the point is valid; rows past the window's agents, and invalid points, are zeros (agents
  past `MAX_AGENTS`, nearest first by the window's order, are left out);
- **step**: plays the chosen plan (realised as the closed loop realises it, `planners.library`)
  for one replanning period (``period_s``, default 1 s) in the simulator;
- **reward**: progress along the road over the period divided by what the speed limit allows
  in it (1.0 = driving at the limit), minus `COLLISION_PENALTY` when the ego collides in it;
- **terminated**: the ego collided, or its centre passed the road's end; **truncated**: the
  scenario's ``duration_s`` is played (counted from the first observation);
- **info**: ``t_s``, ``plan`` (the chosen plan's name), ``progress_m``, ``collision``,
  ``leaves_road`` (the plan asked for a lane change off the road).

``reset(seed=...)`` warms the traffic up (the scenario's warm-up) and drives 3 s with ``keep`` so
that the first observation has its history; the same seed gives the same episode. Predicted
futures in the observation and the oracle's true scores (exact branches) are not offered yet.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from epgsim.core import KEEP, N_HISTORY, STEP_S

#: rows of the observation (the ego and its nearest neighbours)
MAX_AGENTS = 16
#: subtracted from the reward when the ego collides in a step
COLLISION_PENALTY = 10.0
#: bounds of the observation's positions [m] (a window spans +/-27 m, its history at most 3 s
#: of relative motion more)
BOUND_M = 500.0


class PlanSelectEnv(gym.Env):
    """Module docstring. ``scenario``: a scenario file (or a SUMO configuration) or a loaded
    `epgsim.scenario.Scenario`; ``period_s``: seconds of the chosen plan played per step."""

    metadata = {"render_modes": []}

    def __init__(self, scenario, period_s: float = 1.0):
        from epgsim.scenario import Scenario, load_scenario
        from planners.base import load_planner

        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(Path(scenario))
        self.planner = load_planner(self.scenario.planner, self.scenario)
        self.plan_names = tuple(p.name for p in self.scenario.plans) if self.scenario.planner is None else None
        if self.plan_names is None:
            raise ValueError("PlanSelect-v0 needs the plan library (a scenario without `planner`)")
        self.period = round(period_s / STEP_S)
        if not 1 <= self.period <= 25:
            raise ValueError(f"period_s must be between {STEP_S} and 5 s, got {period_s}")
        self.action_space = gym.spaces.Discrete(len(self.plan_names))
        self.observation_space = gym.spaces.Box(-BOUND_M, BOUND_M, (MAX_AGENTS, N_HISTORY, 3), np.float32)
        self._backend = None
        self._scenes: list = []
        self._steps = 0

    # -- gymnasium ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from epgsim.closedloop.step import run_backend

        self._close_backend()
        episode_seed = int(self.np_random.integers(0, 2**31 - 1)) if seed is None else int(seed)
        self._backend = run_backend(self.scenario)
        self._scenes = [self._backend.reset(episode_seed)]
        for _ in range(N_HISTORY - 1):
            self._scenes.append(self._backend.step(KEEP))
        self._steps = 0
        return self._observation(), {"t_s": float(self._scenes[-1].t), "seed": episode_seed}

    def step(self, action):
        from epgsim.closedloop.step import current_window
        from epgsim.perception import perceived_traffic
        from planners.base import takes_traffic

        if self._backend is None:
            raise RuntimeError("reset() first")
        k = int(action)
        if not self.action_space.contains(k):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        b, s = self._backend, self.scenario
        window = current_window(self._scenes, s)
        extra = {"traffic": perceived_traffic(self._scenes[-1])} if takes_traffic(self.planner) else {}
        plans = self.planner.propose(window, b.ego_state, b.road_geometry, b.limits, **extra)
        plan = plans[k]
        x0 = self._ego_x()
        collided = False
        for c in plan.commands[:self.period]:
            scene = b.step(c)
            self._scenes.append(scene)
            collided |= bool((scene.collisions == scene.ego_id).any())
        self._scenes = self._scenes[-N_HISTORY:]
        self._steps += self.period
        progress = self._ego_x() - x0
        reward = progress / (s.road.speed_limit_mps * self.period * STEP_S) - (COLLISION_PENALTY if collided else 0.0)
        terminated = collided or self._ego_x() > s.road.length_m
        truncated = not terminated and self._steps * STEP_S >= s.duration_s - 1e-9
        info = {"t_s": float(self._scenes[-1].t), "plan": plan.name, "progress_m": float(progress),
                "collision": collided, "leaves_road": bool(plan.leaves_road)}
        return self._observation(), float(reward), bool(terminated), bool(truncated), info

    def close(self) -> None:
        self._close_backend()
        super().close()

    # -- helpers ----------------------------------------------------------------------------
    def _ego_x(self) -> float:
        sc = self._scenes[-1]
        return float(sc.xy[sc.ego_index, 0])

    def _observation(self) -> np.ndarray:
        from epgsim.closedloop.step import current_window

        w = current_window(self._scenes, self.scenario)
        n = min(w.n_agents, MAX_AGENTS)
        obs = np.zeros((MAX_AGENTS, N_HISTORY, 3), np.float32)
        valid = w.history_valid[:n]
        obs[:n, :, :2] = np.clip(np.where(valid[..., None], w.history[:n], 0.0), -BOUND_M, BOUND_M)
        obs[:n, :, 2] = valid
        return obs

    def _close_backend(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None
