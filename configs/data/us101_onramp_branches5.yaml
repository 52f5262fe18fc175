# The default scenario with five counterfactual branches per decision in the training data (the experiment of adoption_rule.txt beside this file).
# US-101-like freeway (Hollywood Freeway, Los Angeles, as in NGSIM): 5 lanes plus an on-ramp
# merge with an acceleration lane, moderate congestion held by a downstream bottleneck,
# mixed classes. The default scenario of `epgsim run` / `make run`.
name: us101_onramp
seed: 101
duration_s: 60
backend: sumo
road:
  type: onramp
  lanes: 5
  length_m: 2500
  lane_width_m: 3.7
  speed_limit_mps: 29.06      # 65 mph
  ramp:
    merge_x_m: 500
    accel_lane_length_m: 200
    ramp_length_m: 250
    demand_vph: 700
  bottleneck:
    start_x_m: 1900
    length_m: 300
    speed_limit_mps: 5.0
traffic:
  preset: moderate
  # Tuned against the real US-101 excerpts (../shared/data/ngsim_us101_dev; results/realism/):
  # demand above the bottleneck's capacity, short headways, imperfect drivers (SUMO sigma 1.0)
  # whose desired speeds centre on 21 m/s as in the real peak (95% of real speeds < 20 m/s).
  demand_vph_per_lane: [2300, 2300, 2300, 2300, 2300]
  mix: {car: 0.88, truck: 0.09, motorcycle: 0.03}
  behaviour:
    imperfection: 1.0
    time_headway_s: 0.9
    min_gap_m: 1.5
    accel_mps2: 1.5
    speed_factor_mean: 0.72
  warmup_s: 200
ego:
  lane: 2                     # 0 = leftmost
  start_x_m: 700
sampling: {rate_hz: 5, history_s: 3.0, horizon_s: 5.0}
neighbourhood: {longitudinal_m: 27.43, adjacent_lanes: 1}
plans:
  - {name: keep, kind: keep}
  - {name: accelerate, kind: accelerate, accel_mps2: 1.0}
  - {name: decelerate, kind: decelerate, accel_mps2: -2.0}
  - {name: change_left, kind: change_left}
  - {name: change_right, kind: change_right}
  - {name: decelerate_left, kind: decelerate_left, accel_mps2: -1.5}
scoring: {braking_check: true}  # the braking-leader plan check (README, "The closed loop"); the default
predictor: {checkpoint: default}
output: {dir: results/runs}
generation: {branches_per_decision: 5}  # default 1
