"""What a study samples: ``SweepSpec``, over the quantities of ``axes.AXES``."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math

import numpy as np

from aerobull_jax import axes


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sample. ``ranges`` maps a name of ``axes.AXES`` to (lo, hi): uniform
    samples, or a grid of ``grid[name]`` points. Names not given keep their nominal.
    ``table`` gives explicit samples instead (name -> values)."""

    ranges: dict = dataclasses.field(default_factory=dict)
    samples: int = 64
    grid: dict = dataclasses.field(default_factory=dict)
    seed: int = 0
    duration: float | None = None  # s; default: the task's scored run (Task 1: up to the end of Zone 2)
    table: dict = dataclasses.field(default_factory=dict)  # explicit samples: name -> values
    #: each run of this many consecutive samples reads one noise and gust sequence (the key of
    #: its group's index): common random numbers for a design whose rows differ in one factor
    #: (Saltelli's, ``jobs.robust``), so that a difference between them is the factor's, not the noise's
    noise_group: int = 1

    def __post_init__(self):
        if self.table:
            lens = {len(v) for v in self.table.values()}
            if len(lens) != 1 or 0 in lens:
                raise ValueError("table: every column needs the same, non-zero length")
            for name, col in self.table.items():
                a = axes.get(name)
                col = np.asarray(col, dtype=float)
                if not np.all(np.isfinite(col) & (col >= a.lo) & (col <= a.hi)):
                    raise ValueError(f"table {name}: values must be finite and within [{a.lo:g}, {a.hi:g}] {a.unit}")
            if self.ranges or self.grid:
                raise ValueError("give either a table of samples or ranges, not both")
        for name, r in self.ranges.items():
            a = axes.get(name)
            lo, hi = r
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ValueError(f"{name}: range {lo}:{hi} must be finite with lo <= hi")
            if lo < a.lo or hi > a.hi:
                raise ValueError(f"{name}: range {lo:g}:{hi:g} is outside [{a.lo:g}, {a.hi:g}] {a.unit}"
                                 + (f" ({a.why})" if a.why else ""))
        for name, k in self.grid.items():
            if name not in self.ranges:
                raise ValueError(f"grid parameter {name!r} has no range")
            if int(k) < 1:
                raise ValueError(f"grid {name}: the number of points must be >= 1, got {k}")
        if not self.grid and int(self.samples) < 1:
            raise ValueError(f"samples must be >= 1, got {self.samples}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"duration must be > 0, got {self.duration}")
        if int(self.noise_group) < 1:
            raise ValueError(f"noise_group must be >= 1, got {self.noise_group}")

    @property
    def n(self) -> int:
        if self.table:
            return len(next(iter(self.table.values())))
        if self.grid:
            return math.prod(int(k) for k in self.grid.values()) * (int(self.samples) if self.random_names else 1)
        return int(self.samples)

    @property
    def random_names(self):
        return [k for k in self.ranges if k not in self.grid]

    @property
    def varied(self) -> tuple:
        """The names this spec draws or lists (the others keep their nominal)."""
        return tuple(self.table) if self.table else tuple(self.ranges)

    def draw(self) -> dict:
        """name -> (n,) float64 array of every quantity of ``axes.AXES``, in the table's order."""
        if self.table:
            return {k: np.asarray(self.table[k], dtype=np.float64) if k in self.table
                    else np.full(self.n, a.nominal) for k, a in axes.AXES.items()}
        rng = np.random.default_rng(self.seed)
        if self.grid:
            pts = np.array(list(itertools.product(*[np.linspace(*self.ranges[k], int(self.grid[k]))
                                                    for k in self.grid])))
            pts = np.repeat(pts, int(self.samples) if self.random_names else 1, axis=0)
            out = {k: pts[:, i] for i, k in enumerate(self.grid)}
        else:
            out = {}
        n = self.n
        for name, a in axes.AXES.items():  # fixed order: the same seed gives the same samples
            if name in out:
                continue
            out[name] = rng.uniform(*self.ranges[name], n) if name in self.ranges else np.full(n, a.nominal)
        return {k: out[k] for k in axes.AXES}

    def fingerprint(self) -> str:
        blob = json.dumps({"table": {k: list(map(float, v)) for k, v in sorted(self.table.items())},
                           "ranges": {k: list(v) for k, v in sorted(self.ranges.items())},
                           "grid": dict(sorted(self.grid.items())), "samples": self.samples,
                           "seed": self.seed, "duration": self.duration,
                           **({"noise_group": int(self.noise_group)} if self.noise_group != 1 else {}),
                           # the grid's axes in their order: it is the samples' order (itertools.product)
                           **({"grid_order": list(self.grid)} if len(self.grid) > 1 else {})},
                          sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]
