"""`epgsim bench noise` on a tiny scenario: the same seed gives an exact control, another seed
moves the futures."""

import pytest
import yaml
from backend_checks import TINY_ONRAMP

from epgsim.bench import bench_noise

TINY = {**TINY_ONRAMP, "name": "tiny_noise", "duration_s": 8}


@pytest.mark.slow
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


def test_bench_predict_repeats_give_the_median_of_the_runs(monkeypatch):
    """``ms`` is the median over the repeats of each run's median, cell by cell; the K=5 / K=1
    ratio the median of the runs' ratios. Timings replaced by a scripted sequence."""
    import torch

    import epgsim.predict.bench as B

    runs = iter([{1: 10.0, 5: 20.0}, {1: 12.0, 5: 36.0}, {1: 11.0, 5: 11.0}])
    monkeypatch.setattr(B, "measure", lambda model, n, calls, ks: next(runs))
    call_runs = iter([{"call_ms": 21.0, "forward_ms": 20.0}, {"call_ms": 40.0, "forward_ms": 36.0},
                      {"call_ms": 12.0, "forward_ms": 11.0}])
    monkeypatch.setattr(B, "measure_call", lambda model, n, k, calls: next(call_runs))
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)  # leave the test process's alone
    with torch.random.fork_rng():  # the untrained model's seed, not the other tests'
        out = B.bench_predict("no-such-checkpoint", calls=5, agents=(30,), ks=(1, 5), repeats=3)
    assert out["ms"] == {"30": {"1": 11.0, "5": 20.0}} and len(out["runs_ms"]) == 3
    # the median of the runs' ratios (2, 3, 1), not the ratio of the medians (20 / 11)
    assert out["k5_over_k1_at_n30"] == 2.0
    assert {k: out["predictor_call_n30_k5"][k] for k in ("call_ms", "forward_ms")} == {"call_ms": 21.0, "forward_ms": 20.0}


def test_measure_call_times_the_whole_predictor_call():
    """Unmocked, on a small untrained model: both medians are measured (their ratio is a
    timing, left to the benchmark)."""
    import torch

    from epgsim.predict.bench import measure_call
    from epgsim.predict.model import EPGMGCN, ModelConfig

    with torch.random.fork_rng():
        torch.manual_seed(0)
        m = EPGMGCN(ModelConfig(hidden=8))
    t = measure_call(m, n_agents=6, k=2, n_calls=7, warmup=2)
    assert set(t) == {"call_ms", "forward_ms"} and t["call_ms"] > 0 and t["forward_ms"] > 0
