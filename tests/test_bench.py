"""`epgsim bench noise` on a tiny scenario: the same seed gives an exact control, another seed
moves the futures."""

import yaml

from backend_checks import TINY_ONRAMP
from epgsim.bench import bench_noise

TINY = {**TINY_ONRAMP, "name": "tiny_noise", "duration_s": 8}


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
