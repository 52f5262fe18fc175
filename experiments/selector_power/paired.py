"""Two checkpoints judged at the SAME states: one closed loop of the default scenario with both
as predictors (the shipped default as ``epg_mgcn``, the other as ``alt``; constant velocity as
``cv``) and a selector for each, besides ``keep`` and the oracle. At every state any selector
reached, each predictor's choice (the best plan by its predicted scores, `epgsim.closedloop.choose`)
is judged on that plan's true branch: unsafe = a collision (overlap or the simulator's event) or
a TTC violation (< 0.95 s), as `safety_all_states.py` judges them. Printed per seed and in all:
states, unsafe choices per predictor, the discordant states (one predictor's choice unsafe, the
other's not), an exact McNemar test over them and a sign test by seed (consecutive decisions of
one conflict are not independent), the choices that differ between the two checkpoints, and
(2026-12-17) how many of each predictor's choices collide.

    .venv/bin/python experiments/selector_power/paired.py CKPT SEEDS > OUT.txt
"""

import sys

from analyse import sign_p  # this directory's analyse.py
from epgsim.cli.loop_cmds import loop_predictor_loader
from epgsim.evaluate import safety as S
from epgsim.closedloop import SELECTORS, choose, closed_loop
from epgsim.scenario import load_scenario
from planners.base import load_planner

JUDGED = ("epg_mgcn", "alt", "cv")


def collided(d, plan: str) -> bool:
    k = d.plan_names.index(plan)
    return bool(d.safety["true"][k]["collided"] or d.true_collision_event[k])


def unsafe(d, plan: str) -> bool:
    k = d.plan_names.index(plan)
    return collided(d, plan) or bool(S.ttc_violation(d.safety["true"][k]["min_ttc_s"]))


def main(ckpt: str, seeds: str) -> None:
    import torch

    from epgsim.predict import checkpoint as ck
    from epgsim.predict.base import TorchPredictor

    sc = load_scenario("scenarios/us101_onramp.yaml")
    base = loop_predictor_loader(sc)

    def load() -> dict:
        preds = dict(base())
        torch.set_num_threads(1)
        model, _, _ = ck.load(ck.resolve(ckpt))
        preds["alt"] = TorchPredictor(model).predict
        return preds

    print(f"epg_mgcn = {sc.predictor.checkpoint}, alt = {ckpt}; seeds {seeds}")
    print("seed states unsafe(epg_mgcn) unsafe(alt) unsafe(cv) only_epg_mgcn only_alt choices_differ")
    tot = {"states": 0, "differ": 0, **{s: 0 for s in JUDGED}}
    collisions = {s: 0 for s in JUDGED}
    disc_a = disc_b = seeds_a = seeds_b = 0
    listed = []
    for seed in map(int, seeds.split(",")):
        res = closed_loop(sc, seed, load_planner(sc.planner, sc), sc.planner or "library", load,
                          SELECTORS + ("alt",), workers=2)
        n, bad, only_a, only_b, differ = len(res.decisions), {s: 0 for s in JUDGED}, 0, 0, 0
        for d in res.decisions:
            ch = {s: choose(d, s) for s in JUDGED}
            u = {s: unsafe(d, ch[s]) for s in JUDGED}
            for s in JUDGED:
                bad[s] += u[s]
                collisions[s] += collided(d, ch[s])
            differ += ch["epg_mgcn"] != ch["alt"]
            if u["epg_mgcn"] != u["alt"]:
                only_a += u["epg_mgcn"]
                only_b += u["alt"]
                listed.append(f"  seed {seed} t {d.t_s:.1f} s, state of {'|'.join(d.selectors)}: epg_mgcn "
                              f"{ch['epg_mgcn']} ({'unsafe' if u['epg_mgcn'] else 'safe'}), alt {ch['alt']} "
                              f"({'unsafe' if u['alt'] else 'safe'})")
        print(seed, n, bad["epg_mgcn"], bad["alt"], bad["cv"], only_a, only_b, differ, flush=True)
        tot["states"] += n
        tot["differ"] += differ
        for s in JUDGED:
            tot[s] += bad[s]
        disc_a, disc_b = disc_a + only_a, disc_b + only_b
        seeds_a += only_a > only_b
        seeds_b += only_b > only_a
    print(f"all: {tot['states']} states; unsafe choices epg_mgcn {tot['epg_mgcn']}, alt {tot['alt']}, cv {tot['cv']}; "
          f"the two checkpoints choose differently at {tot['differ']}")
    print(f"discordant states: only epg_mgcn's choice unsafe {disc_a}, only alt's {disc_b}; exact McNemar p = "
          f"{sign_p(disc_a, disc_b):.3f} (states as independent); by seed: epg_mgcn worse on {seeds_a}, "
          f"alt worse on {seeds_b}, sign test p = {sign_p(seeds_a, seeds_b):.3f}")
    print("collisions of the choices: " + ", ".join(f"{s} {collisions[s]}" for s in JUDGED))
    print("\n".join(listed))


if __name__ == "__main__":  # the closed loop spawns its simulation's root process
    main(sys.argv[1], sys.argv[2])
