# epgsim calibrate: the traffic.behaviour block
traffic:
  behaviour:
    time_headway_s: 0.653
    min_gap_m: 3.996
    accel_mps2: 2.448
    decel_mps2: 2.322
    imperfection: 0.649
    speed_factor_mean: 0.932
    speed_factor_dev: 0.148
    lc_strategic: 1.0
    lc_cooperative: 1.0
    lc_speed_gain: 2.796
    lc_keep_right: 1.0
    lane_change_duration_s: 3.0
