# I-80-like freeway (Emeryville, California, as in NGSIM): 6 lanes plus an on-ramp, congested,
# stop-and-go: demand well above the capacity of a slow downstream bottleneck.
name: i80_congested
seed: 80
duration_s: 60
backend: sumo
road:
  type: onramp
  lanes: 6
  length_m: 2200
  lane_width_m: 3.7
  speed_limit_mps: 29.06
  ramp:
    merge_x_m: 450
    accel_lane_length_m: 180
    ramp_length_m: 250
    demand_vph: 900
  bottleneck:
    start_x_m: 1700
    length_m: 300
    speed_limit_mps: 5.0
traffic:
  preset: congested
  mix: {car: 0.9, truck: 0.07, motorcycle: 0.03}
  behaviour: {imperfection: 0.7, time_headway_s: 1.3}
  warmup_s: 240
ego:
  lane: 3
  start_x_m: 650
