# The family of roads the shipped `family` checkpoint is fine-tuned on (docs/families.md): every episode
# of `epgsim generate` draws its own road, traffic and backend from the `family` section by its
# seed; the rest of the file is each drawn scenario's base (the default scenario's traffic, tuned
# to US-101). Free flow to stop-and-go, 2 to 6 lanes, straight or with an on-ramp, 22 to 36 m/s
# limits, SUMO and highway-env.
name: default_family
seed: 0
duration_s: 60
backend: sumo
road:
  type: onramp
  lanes: 5
  length_m: 2500
  lane_width_m: 3.7
  speed_limit_mps: 29.06
  ramp: {merge_x_m: 500, accel_lane_length_m: 200, ramp_length_m: 250, demand_vph: 700}
  bottleneck: {start_x_m: 1900, length_m: 300, speed_limit_mps: 5.0}
traffic:
  preset: moderate
  mix: {car: 0.88, truck: 0.09, motorcycle: 0.03}
  behaviour: {imperfection: 1.0, time_headway_s: 0.9, min_gap_m: 1.5, accel_mps2: 1.5, speed_factor_mean: 0.72}
  warmup_s: 200
ego:
  lane: 1
  start_x_m: 700
generation:
  branch_plans: library   # one branch per plan of the library at each decision, as the closed loop plays them
family:
  - {field: backend, choices: [sumo, highway_env], weights: [3, 1]}
  - {field: road.type, choices: [straight, onramp]}
  - {field: road.lanes, range: [2, 6], integer: true}
  - {field: road.speed_limit_mps, range: [22.0, 36.0], decimals: 2}
  - {field: traffic.preset, choices: [free, moderate, congested]}
  - field: road.bottleneck          # none (free flow where demand allows), a hard or a soft one
    choices:
      - null
      - {start_x_m: 1900, length_m: 300, speed_limit_mps: 5.0}
      - {start_x_m: 1900, length_m: 300, speed_limit_mps: 10.0}
  - {field: traffic.behaviour.speed_factor_mean, range: [0.7, 1.05], decimals: 3}
  - {field: traffic.behaviour.time_headway_s, range: [0.8, 1.6], decimals: 2}
  - field: traffic.mix
    choices:
      - {car: 0.88, truck: 0.09, motorcycle: 0.03}
      - {car: 0.75, truck: 0.2, motorcycle: 0.05}
      - {car: 0.97, truck: 0.02, motorcycle: 0.01}
