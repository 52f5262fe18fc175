"""Side by side: two `epgsim seeds` selectors.json files (check off, check on), per selector
and per seed; the adoption rule's three quantities for epg_mgcn (adoption_rule.txt)."""
import json
import sys

off, on = (json.load(open(p)) for p in sys.argv[1:3])
print(f"{'selector':<10}{'':>4}{'coll':>6}{'TTC v':>7}{'regret':>8}{'lost':>8}{'progress m':>12}")
for sel in ("epg_mgcn", "cv", "keep", "oracle"):
    for tag, d in (("off", off), ("on", on)):
        s = d["selectors"][sel]
        print(f"{sel:<10}{tag:>4}{s['collisions']:>6}{s['ttc_violations']:>7}{s['regret']:>8.3f}"
              f"{s['regret_score']:>8.4f}{s['progress_m']:>12.1f}")
print("\nper seed, TTC violations off -> on:")
for a, b in zip(off["per_run"], on["per_run"]):
    print(f"  seed {a['seed']}: " + ", ".join(f"{sel} {a[sel]['ttc_violations']}->{b[sel]['ttc_violations']}"
                                            for sel in ("epg_mgcn", "cv", "keep", "oracle")))
e0, e1 = off["selectors"]["epg_mgcn"], on["selectors"]["epg_mgcn"]
a = e1["ttc_violations"] + e1["collisions"] < e0["ttc_violations"] + e0["collisions"]
b = e1["regret_score"] <= e0["regret_score"] + 0.005
c = e1["progress_m"] >= 0.98 * e0["progress_m"]
print(f"\nrule: (a) fewer violations+collisions {a}; (b) score lost at most +0.005 {b}; "
      f"(c) progress at most 2% lower {c} -> {'ADOPT' if a and b and c else 'do not adopt'}")
