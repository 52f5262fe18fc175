# highway-env (gymnasium) scenario: 4 lanes, mixed cars, trucks and motorcycles, moderate
# density around the ego (highway-env simulates a moving window around the ego).
name: highway_env_mixed
seed: 7
duration_s: 40
backend: highway_env
road:
  type: straight
  lanes: 4
  length_m: 5000
  lane_width_m: 3.7
  speed_limit_mps: 30.0
traffic:
  preset: moderate
  mix: {car: 0.8, truck: 0.15, motorcycle: 0.05}
ego:
  lane: 1
  start_x_m: 400
