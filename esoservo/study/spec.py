"""What a study is, as plain data: the Study, its Factors and Points, the statuses a point
ends in, and StudyError. Every other module of the room reads or fills these."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from esoservo.cosim import ConfigurationError
from esoservo.runs.spec import Spec

STATUSES = ("ok", "diverged", "failed", "timeout", "lost")
RERUN = ("timeout", "lost")      # statuses a rerun tries again; the others are results
MAX_POINTS = 10**6               # a study of more points is refused unless --max-points says so
DESIGNS = ("monte_carlo", "sobol", "morris")   # how the random factors are sampled


class StudyError(ConfigurationError):
    """A study file or its input is wrong: one line per mistake, naming the file, the key and
    what is accepted."""


@dataclass
class Factor:
    name: str
    keys: list            # override keys set together (grid / random), [] for levels
    values: list          # grid: values; levels: level names; random: draws
    kind: str             # "grid", "levels" or "random"
    levels: dict = field(default_factory=dict)   # level name -> {key: value}
    unit: str = ""
    law: tuple | None = None   # random: ("uniform" | "normal" | "lognormal", [two parameters])


@dataclass
class Point:
    index: int
    values: dict          # factor name -> value (level name for level factors)
    overrides: dict       # "inst.var" / "simulation.key" -> text, as `esoservo run --set`
    key: str = ""
    row: int | None = None   # the row of the random factors' design (None: no random factor)


@dataclass
class Study:
    path: Path
    description: str
    scenario: Path
    fixed: dict           # [set] + command-line overrides: key -> value
    factors: list
    combine: str
    timeout: float | None
    scenario_metrics: bool
    signal_stats: dict    # signal -> [stat, ...]
    diverge: dict         # signal -> limit
    trace: dict | None    # {"signals": [...], "points": n}
    figure_metrics: list
    native: bool = False  # our FMUs' Python-free builds (fmus/native/) in place of the Python ones
    fmus: str | None = None   # the folder of our FMUs for a shipped scenario (esoservo.runs.workspace)
    design: str = "monte_carlo"   # how the random factors are sampled (DESIGNS)
    seed: int = 0
    samples: int | None = None    # [random] samples: draws, or Sobol base samples / Morris trajectories
    morris_levels: int = 4
    spec_limits: dict = field(default_factory=dict)   # metric -> upper limit ([spec])
    true_error: bool = False   # the system has TRUE_ERROR's variables: TRUE_METRICS are collected
    metrics_definition: dict | None = None   # the base scenario's [metrics] (None: our controller's)
    scenario_units: dict = field(default_factory=dict)   # scenario metric -> unit, as `run` names them
    run_spec: Spec | None = None   # the run's spec (the scenario's [spec] or the study's): a verdict per run
    spec_input: str | None = None  # the input its voltage and chatter bounds read (None: no such bounds)
    nominal: dict = field(default_factory=dict)   # factor name -> the base scenario's value
    points: list = field(default_factory=list)
    units: dict = field(default_factory=dict)    # column -> unit
    guids: dict = field(default_factory=dict)    # instance -> GUID

    @property
    def metric_names(self):
        names = list(self.scenario_units) if self.scenario_metrics else []
        return names + [f"{s}({sig})" for sig, stats in self.signal_stats.items() for s in stats]

    def spec(self):
        """What a worker needs besides the scenario and the overrides (plain data)."""
        return {"scenario_metrics": list(self.scenario_units) if self.scenario_metrics else [],
                "metrics_definition": self.metrics_definition,
                "run_spec": None if self.run_spec is None else self.run_spec.to_table(),
                "spec_input": self.spec_input, "signal_stats": self.signal_stats,
                "diverge": self.diverge, "trace": self.trace, "timeout": self.timeout,
                "native": self.native, "fmus": self.fmus}
