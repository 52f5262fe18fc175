"""`epgsim bench noise` on a tiny scenario: the same seed gives an exact control, another seed
moves the futures."""

import yaml

from epgsim.bench import bench_noise

TINY = {
    "name": "tiny_noise", "backend": "sumo", "duration_s": 8,
    "road": {"type": "onramp", "lanes": 3, "length_m": 1200,
             "ramp": {"merge_x_m": 250, "accel_lane_length_m": 120, "demand_vph": 500},
             "bottleneck": {"start_x_m": 1000, "length_m": 150, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1900, 2000, 2100], "warmup_s": 70,
                "mix": {"car": 0.7, "truck": 0.2, "motorcycle": 0.1}},
    "ego": {"lane": 1, "start_x_m": 500},
}


def test_bench_noise_same_seed_is_exact_and_another_seed_is_not(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    same = bench_noise(path, seeds=(3,), every_s=5.0, other_seed_offset=0, log=lambda _: None)
    assert same["decisions"] == 1  # 8 s: one decision, at 3 s
    assert same["keep_moved_by_noise_mean_m"] == 0.0 and same["plan_effect_moved_by_noise_mean_m"] == 0.0
    assert same["true_plan_effect_mean_m"] > 0.0
    other = bench_noise(path, seeds=(3,), every_s=5.0, log=lambda _: None)
    assert other["true_plan_effect_mean_m"] == same["true_plan_effect_mean_m"]  # the same first play
    assert other["keep_moved_by_noise_mean_m"] > 0.0
