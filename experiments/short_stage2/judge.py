"""The short stage 2 (plan.txt): every snapshot's numbers, the selection and the rule's
conditions, from the files reproduce.sh writes into results/benchmarks/short_stage2: eval_synthetic.json and
eval_ngsim.json (`epgsim eval`, the snapshots as sNNN beside the default as epg_mgcn),
same_states/selectors.json (`epgsim seeds` on 101-105 with every snapshot as a --predictor) and,
once the selected candidate's paired run exists, paired_161-170.txt (selector_power/paired.py).

    .venv/bin/python experiments/short_stage2/judge.py > results/benchmarks/short_stage2/outcome.txt

The same rule for another run of snapshots (experiments/mixed_stage2/plan.txt): its
directory, its checkpoint's stem under data/models and its last step as arguments,

    .venv/bin/python experiments/short_stage2/judge.py results/benchmarks/mixed_stage2 gm2 1104
"""

import json
import re
import sys
from pathlib import Path

D = Path(__file__).resolve().parents[2] / "results" / "benchmarks" / "short_stage2"
MODELS = Path("data/models")
STAGE1_MIN = 49.725  # guided_lat10_b5.pt's recorded training loop (guided_lateral/stage1/outcome.txt)
DEFAULT_SHARE = 0.7628  # the default's share behind on 101-105 (results/seeds_default; plan.txt)


def load(p):
    return json.loads(Path(p).read_text())


def main(D: Path = D, stem: str = "gs2", last: int = 552) -> None:
    from epgsim.predict.tables import record_wall_s
    from epgsim.predict.checkpoint import load as load_checkpoint

    syn, ngs = load(D / "eval_synthetic.json")["models"], load(D / "eval_ngsim.json")["models"]
    cf = load(D / "same_states" / "selectors.json")["counterfactual"]
    names = sorted((n for n in syn if re.fullmatch(r"s\d{3,}", n)), key=lambda n: int(n[1:]))
    cv, old = syn["cv"], syn["epg_mgcn"]
    print(f"the default at the same states: share behind {cf['epg_mgcn']['plan_effect_share_behind']:.4f} "
          f"(plan.txt's {DEFAULT_SHARE}); ADE / CV {old['ade'] / cv['ade']:.4f}")
    print("candidate | stage-2 steps | v3 ADE | ADE / CV | RMSE@5s / CV | planned behind ADE | US-101 ADE | "
          "US-101 RMSE@5s | share behind (same states) | share, all | training min | (a) (b) (c) (e)")
    eligible = {}
    for n in names:
        step = int(n[1:])
        path = MODELS / f"{stem}.step{step:06d}.pt" if step != last else MODELS / f"{stem}.pt"
        meta = load_checkpoint(path)[2]
        minutes = STAGE1_MIN + record_wall_s(meta) / 60
        m, g = syn[n], ngs[n]
        ok = {"a": m["planned_behind"]["ade"] < old["planned_behind"]["ade"],
              "b": m["ade"] / cv["ade"] <= 0.500,
              "c": g["ade"] <= 1.02 * ngs["epg_mgcn"]["ade"] and g["rmse_s"]["5"] < ngs["cv"]["rmse_s"]["5"],
              "e": minutes <= 60.0}
        share = cf[n]["plan_effect_share_behind"]
        print(f"{n} | {step} | {m['ade']:.4f} | {m['ade'] / cv['ade']:.4f} | {m['rmse_s']['5'] / cv['rmse_s']['5']:.4f} | "
              f"{m['planned_behind']['ade']:.4f} | {g['ade']:.4f} | {g['rmse_s']['5']:.4f} | {share:.4f} | "
              f"{cf[n]['plan_effect_share']:.4f} | {minutes:.1f} | " + " ".join("yes" if ok[c] else "NO" for c in "abce"))
        if all(ok.values()):
            eligible[n] = share
    print(f"bounds: (a) < {old['planned_behind']['ade']:.4f}; (b) <= 0.500; (c) ADE <= {1.02 * ngs['epg_mgcn']['ade']:.4f} "
          f"and RMSE@5s < {ngs['cv']['rmse_s']['5']:.4f}; (e) <= 60 min")
    if not eligible:
        print("selection: no candidate meets (a), (b), (c) and (e): nothing is adopted")
        return
    pick = min(eligible, key=eligible.get)
    print(f"selection: {pick} (lowest share behind among {', '.join(eligible)})")
    d_ok = eligible[pick] < DEFAULT_SHARE
    print(f"(d) share behind at the same states {eligible[pick]:.4f} < {DEFAULT_SHARE}: {'yes' if d_ok else 'NO'}")
    paired = D / "paired_161-170.txt"
    if not paired.is_file():
        print("(f) not yet run")
        return
    text = paired.read_text()
    unsafe = re.search(r"unsafe choices epg_mgcn (\d+), alt (\d+), cv (\d+)", text)
    coll = re.search(r"collisions of the choices: epg_mgcn (\d+), alt (\d+), cv (\d+)", text)
    u_old, u_new = int(unsafe[1]), int(unsafe[2])
    c_old, c_new = int(coll[1]), int(coll[2])
    f_ok = u_new <= u_old + 2 and c_new <= c_old
    print(f"(f) seeds 161-170, same states: unsafe choices {u_new} (default {u_old}, at most {u_old + 2}); "
          f"collisions {c_new} (default {c_old}): {'yes' if f_ok else 'NO'}")
    print(f"adopt {pick}: {'yes' if d_ok and f_ok else 'no'}")


if __name__ == "__main__":
    main(*((Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])) if len(sys.argv) > 1 else ()))
