"""tune's search: the rules' linear screening, then short runs of our FMUs on the nonlinear
loop (friction, quantization, saturation, load, the switching term), until the spec is met
with margin or no candidate is left.

The linear analysis cannot see what is not linear (a switching term, friction), so each
candidate is run in the variants its law's tune object gives (esoservo/tune/laws/<law>.py:
initial robust gains, fixed robust gains, or the candidate alone).
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from esoservo.controller_fmu.laws import Gains

from . import rules
from .laws import tune_law
from .motorfile import MotorFile
from .scenario import RunMetrics, result_metrics, run, scenario_text

MARGIN = 0.8                          # 1, the share of each spec limit a run may take to be accepted
MAX_CANDIDATES = 5                    # gain sets of the screening run on the nonlinear loop
# benchmarks/bench_tune.py --cluster measures these (2 cores, load average 10-13 from other
# work: start-up 21.6 s native, 34.9 s Python builds; a round of 2 warm runs on 2 workers 2.7 x
# one run here, i.e. no core free; with the cores free a round of 2 takes about one run's time)
CLUSTER_START_S = 20.0                # s, a local cluster up and each worker's first run done
CLUSTER_RUN_FACTOR = 1.0              # 1, a warm run on a free worker against one here


@dataclass
class Trial:
    gains: Gains
    Ts: float
    metrics: RunMetrics
    seconds: float                    # s, wall time of the run

    def score(self, motor: MotorFile) -> float:
        s = self.metrics.max_error / motor.max_error
        if motor.max_chatter is not None:
            s = max(s, self.metrics.chatter / motor.max_chatter)
        return s + (10.0 if self.metrics.saturated > 0 else 0.0)


@dataclass
class Search:
    law: str
    candidates: list                  # rules.Candidate, best first
    trials: list = field(default_factory=list)
    chosen: Trial | None = None
    cluster: bool = False             # the runs after the first went to a local Dask cluster


def search(law: str, motor: MotorFile, nominal, fmu_dir: Path, native: bool = True,
           log=lambda text: None, workers: int | None = None) -> Search:
    """Screen, then run; Search.chosen is the accepted trial (None: no run met the spec): the
    first run here, the others here too or on a local Dask cluster (use_cluster's rule)."""
    cands = rules.candidates(law, motor, nominal)
    found = Search(law, cands)
    stable = [c for c in cands if c.stable]
    if not stable or min(c.score for c in stable) > rules.HOPELESS:
        return found        # clearly cannot be: the switching term does not win a factor of 4
    robust = []
    for cand in stable:      # the margins only of as many as are run: they take a while
        if rules.robust(cand, nominal, law):
            robust.append(cand)
            if len(robust) == MAX_CANDIDATES:
                break
    stable = robust or stable
    runs = [(gains, cand.Ts) for cand in stable[:MAX_CANDIDATES]
            for gains in tune_law(law).variants(motor, nominal, cand)]
    with tempfile.TemporaryDirectory(prefix="esoservo-tune-") as tmp:
        paths = []
        for i, (gains, Ts) in enumerate(runs):
            paths.append(Path(tmp) / f"trial_{i + 1}.toml")
            paths[-1].write_text(scenario_text(motor, nominal, law, gains, Ts, fmu_dir, Path(tmp)))

        def record(i, metrics, seconds) -> bool:
            trial = Trial(runs[i][0], runs[i][1], metrics, seconds)
            found.trials.append(trial)
            log(f"trial {len(found.trials)}: {_describe(law, *runs[i])}: max error "
                f"{metrics.max_error:.3g} rad, chattering {metrics.chatter:.3g} V")
            if metrics.meets(motor, MARGIN):
                found.chosen = trial
            return found.chosen is not None

        for i, path in enumerate(paths):
            if i and use_cluster(len(runs) - i, found.trials[-1].seconds, workers):
                found.cluster = True
                log(f"the {len(runs) - i} runs left on a local Dask cluster of "
                    f"{workers or default_workers()} workers")
                for j, (metrics, seconds) in enumerate(_on_cluster(paths[i:], motor, native, workers)):
                    if record(i + j, metrics, seconds):
                        break
                break
            if record(i, *run_trial(str(path), motor, native)):
                break
    return found


def run_trial(path: str, motor: MotorFile, native: bool) -> tuple[RunMetrics, float]:
    """One run of a trial scenario: its spec metrics and wall time (s). Module level: a Dask
    worker runs it as it is."""
    start = time.perf_counter()
    result = run(Path(path), native=native)
    return result_metrics(result, motor), time.perf_counter() - start


def use_cluster(remaining: int, seconds_per_run: float, workers: int | None,
                free_cores: float | None = None) -> bool:
    """The rule, asked after each run here: the runs left go to a local Dask cluster when
    starting it (CLUSTER_START_S, each worker's first run included) and running them as many
    at a time as there are workers and free cores, each CLUSTER_RUN_FACTOR as long as the last
    run here took, is expected to be faster than running them one after another here (which
    may also stop early, at the first that meets the spec; the cluster runs them all).
    workers: None = one per core, 0 or 1 = never; free_cores: cores not busy with other work
    (default: cores - the 1-min load average + 1, this process counting in the load)."""
    workers = default_workers() if workers is None else workers
    if free_cores is None:
        free_cores = default_workers() - os.getloadavg()[0] + 1.0
    at_once = min(workers, math.floor(free_cores))
    if at_once < 2 or remaining < 2:
        return False
    parallel = CLUSTER_START_S + math.ceil(remaining / at_once) * CLUSTER_RUN_FACTOR * seconds_per_run
    return parallel < remaining * seconds_per_run


def default_workers() -> int:
    return os.cpu_count() or 1


def _on_cluster(paths, motor, native, workers):
    """(metrics, seconds) of each trial scenario, in order, run on a new local Dask cluster."""
    from esoservo.study import connect
    client, cluster = connect(workers=workers or default_workers())
    try:
        futures = [client.submit(run_trial, str(p), motor, native, pure=False) for p in paths]
        return client.gather(futures)
    finally:
        client.close()
        cluster.close()


def _describe(law, gains, Ts) -> str:
    from .scenario import GAIN_UNITS
    return ", ".join(f"{g} {getattr(gains, g):.4g} {GAIN_UNITS[g]}" for g in tune_law(law).gain_names) + \
        f", Ts {Ts:g} s"
