"""`epgsim verdict DIR`: the selectors of an `epgsim seeds` folder with 95% bootstrap intervals over
its seeds, paired differences and the seeds a difference needs (`epgsim.evaluate.verdict`)."""

from __future__ import annotations

import math
from pathlib import Path

import click

from epgsim.atomic import write_json, write_text
from epgsim.errors import UserError

#: what is counted per seed: (name, the events of a selector's summary, the exposure)
MEASURES = (("collisions_per_decision", "collisions", "decisions"),
            ("ttc_violations_per_decision", "ttc_violations", "decisions"),
            ("events_per_km", "events", "km"),
            ("regret", "regret_decisions", "decisions"))


def _per_seed(directory: Path) -> tuple[list[int], dict[str, dict[str, list[float]]]]:
    from epgsim.inputs import InputError, load_json

    files = sorted(directory.glob("seed-*/summary.json"), key=lambda p: int(p.parent.name.split("-")[1]))
    if not files:
        raise UserError(f"{directory}: no seed-N/summary.json (an `epgsim seeds` output folder)")
    seeds, out = [], {}
    for f in files:
        try:
            s = load_json(f)
            seeds.append(int(s["seed"]))
            for sel, r in s["selectors"].items():
                d = out.setdefault(sel, {k: [] for k in ("collisions", "ttc_violations", "events", "decisions",
                                                         "km", "regret_decisions")})
                d["collisions"].append(r["collisions"])
                d["ttc_violations"].append(r["ttc_violations"])
                d["events"].append(r["collisions"] + r["ttc_violations"])
                d["decisions"].append(r["decisions"])
                d["km"].append(r["progress_m"] / 1000.0)
                d["regret_decisions"].append(r["regret"] * r["decisions"])
        except (InputError, KeyError, TypeError, ValueError) as e:
            raise UserError(f"{f}: not a closed-loop summary ({e})") from None
    return seeds, out


def _fmt(v: float, digits: int = 3) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


@click.command()
@click.argument("directory", type=click.Path(file_okay=False, exists=True))
def verdict(directory: str) -> int:
    """The selectors of an `epgsim seeds` folder DIR over its seeds: per selector the rates of
    collisions and TTC violations per decision, events per km and regret, each with a 95%
    bootstrap interval over seeds; EPG-MGCN's paired differences to the others; the seeds each
    difference needs. Writes DIR/verdict.json and DIR/verdict.md."""
    import numpy as np

    from epgsim.evaluate import verdict as V

    d = Path(directory)
    seeds, per = _per_seed(d)
    result: dict = {"seeds": seeds, "bootstrap_samples": V.BOOTSTRAP_SAMPLES, "selectors": {}, "paired": {}}
    for sel, c in per.items():
        result["selectors"][sel] = {name: dict(zip(("rate", "lo", "hi"), V.rate_ci(c[ev], c[ex])))
                                    for name, ev, ex in MEASURES}
    base = "epg_mgcn"
    for other in (s for s in per if s not in (base, "oracle")):
        if base not in per:
            break
        a, b = per[base], per[other]
        result["paired"][f"{base}-{other}"] = {}
        for name, ev, ex in MEASURES:
            diff, lo, hi = V.paired_difference_ci(a[ev], a[ex], b[ev], b[ex])
            per_seed = np.asarray(a[ev]) / np.maximum(a[ex], 1e-9) - np.asarray(b[ev]) / np.maximum(b[ex], 1e-9)
            result["paired"][f"{base}-{other}"][name] = {"difference": diff, "lo": lo, "hi": hi,
                                                         "seeds_needed": V.seeds_needed(per_seed)}
    write_json(d / "verdict.json", result)
    lines = [f"# Verdict over seeds {', '.join(map(str, seeds))}", "",
             f"`epgsim verdict {directory}`: 95% bootstrap intervals over seeds ({V.BOOTSTRAP_SAMPLES} resamples).", "",
             "| selector | " + " | ".join(n.replace("_", " ") for n, _, _ in MEASURES) + " |",
             "|---|" + "---|" * len(MEASURES)]
    for sel, r in result["selectors"].items():
        lines.append(f"| {sel} | " + " | ".join(f"{_fmt(r[n]['rate'])} [{_fmt(r[n]['lo'])}, {_fmt(r[n]['hi'])}]"
                                                for n, _, _ in MEASURES) + " |")
    if result["paired"]:
        lines += ["", "Paired differences (same seeds), and the seeds a 95% interval needs to exclude 0 at the "
                  "observed difference:", "", "| pair | " + " | ".join(n.replace("_", " ") for n, _, _ in MEASURES)
                  + " |", "|---|" + "---|" * len(MEASURES)]
        for pair, r in result["paired"].items():
            lines.append(f"| {pair} | " + " | ".join(
                f"{_fmt(r[n]['difference'])} [{_fmt(r[n]['lo'])}, {_fmt(r[n]['hi'])}], {_fmt(r[n]['seeds_needed'], 0)} seeds"
                for n, _, _ in MEASURES) + " |")
    write_text(d / "verdict.md", "\n".join(lines) + "\n")
    click.echo("\n".join(lines))
    click.echo(f"wrote {d}/verdict.json, verdict.md")
    return 0


COMMANDS = (verdict,)
