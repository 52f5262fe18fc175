"""Scenario families: ranges and choices over a scenario's fields (the ``family`` section of a
scenario file), from which every training-data episode draws its own scenario by its seed
(`epgsim.data.family.draw_scenario`). The schema part lives here; drawing, which validates
each drawn scenario, lives in `epgsim.data.family`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, model_validator

from epgsim.scenario_world import _Model

#: the top-level keys a family may not vary (what names and seeds the family itself)
FIXED_KEYS = ("name", "seed", "family", "output")


class Variation(_Model):
    """One field of the scenario, drawn anew for each episode: from ``choices`` (uniformly, or by
    ``weights``) or uniformly from ``range``."""

    field: str = Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$",
                       description="The scenario field to draw, as a dotted path (`road.lanes`, "
                       "`traffic.behaviour.imperfection`, `backend`, or a whole section such as `road.bottleneck`).")
    choices: list[Any] | None = Field(None, min_length=1, description="The values to draw from (numbers, names, "
                                      "mappings for a whole section, null for none).")
    weights: list[float] | None = Field(None, description="The relative weight of each choice (default: equal).")
    range: tuple[float, float] | None = Field(None, description="[lo, hi]: a value drawn uniformly in it.")
    integer: bool = Field(False, description="With `range`: an integer, lo to hi inclusive.")
    decimals: int = Field(3, ge=0, le=9, description="With `range` and not `integer`: the value rounded to this many "
                          "decimals (so that the drawn scenario is written exactly).")

    @model_validator(mode="after")
    def _one_source(self) -> "Variation":
        if (self.choices is None) == (self.range is None):
            raise ValueError("give either choices or range")
        if self.weights is not None:
            if self.choices is None or len(self.weights) != len(self.choices):
                raise ValueError("weights: one per choice")
            if min(self.weights) < 0 or sum(self.weights) <= 0:
                raise ValueError("weights: non-negative, not all 0")
        if self.range is not None and self.range[0] > self.range[1]:
            raise ValueError(f"range: the lower bound {self.range[0]:g} is above the upper {self.range[1]:g}")
        if self.field.split(".")[0] in FIXED_KEYS:
            raise ValueError(f"field: {self.field.split('.')[0]!r} cannot vary within a family")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (consumes the same draws whatever it yields)."""
        if self.choices is not None:
            p = None if self.weights is None else np.asarray(self.weights, float) / sum(self.weights)
            return self.choices[int(rng.choice(len(self.choices), p=p))]
        lo, hi = self.range
        if self.integer:
            return int(rng.integers(int(np.ceil(lo)), int(np.floor(hi)) + 1))
        return round(float(rng.uniform(lo, hi)), self.decimals)
