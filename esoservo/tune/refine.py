"""tune's search: the rules' linear screening, then short runs of our FMUs on the nonlinear
loop (friction, quantization, saturation, load, the switching term), until the spec is met
with margin or no candidate is left.

The linear analysis cannot see the switching term beta_hat*sgn(mu); it is what removes the
slow tail the reference's start leaves in the filters (poles near -1 rad/s), so each
candidate is also run with a few initial robust gains beta_hat0 (rad/s2), smallest first.
"""
from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from esoservo.controller_fmu.laws import Gains

from . import rules
from .motorfile import MotorFile
from .nominal import reference_peaks
from .scenario import RunMetrics, horizon, result_metrics, run, scenario_text

MARGIN = 0.8                          # 1, the share of each spec limit a run may take to be accepted
MAX_CANDIDATES = 5                    # gain sets of the screening run on the nonlinear loop
BETA_HAT0_SHARES = (0.0, 0.01, 0.05, 0.12)   # of (|f|/m + max|x1d''|), rad/s2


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


def _beta_hat0s(motor: MotorFile, nominal) -> list[float]:
    _, acc = reference_peaks(motor, horizon(motor))
    scale = abs(motor.load_torque + motor.disturbance + nominal.l1) / nominal.m + acc
    return [round(share * scale, 3) for share in BETA_HAT0_SHARES]


def search(law: str, motor: MotorFile, nominal, fmu_dir: Path, native: bool = True,
           log=lambda text: None) -> Search:
    """Screen, then run; Search.chosen is the accepted trial (None: no run met the spec)."""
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
    with tempfile.TemporaryDirectory(prefix="esoservo-tune-") as tmp:
        path = Path(tmp) / "trial.toml"
        extra = _beta_hat0s(motor, nominal) if law == "OFCESO" else [None]
        for cand in stable[:MAX_CANDIDATES]:
            for b0 in extra:
                gains = cand.gains if b0 is None else replace(cand.gains, beta_hat0=b0)
                path.write_text(scenario_text(motor, nominal, law, gains, cand.Ts, fmu_dir, Path(tmp)))
                start = time.perf_counter()
                result = run(path, native=native)
                trial = Trial(gains, cand.Ts, result_metrics(result, motor), time.perf_counter() - start)
                found.trials.append(trial)
                log(f"trial {len(found.trials)}: {_describe(law, gains, cand.Ts)}: max error "
                    f"{trial.metrics.max_error:.3g} rad, chattering {trial.metrics.chatter:.3g} V")
                if trial.metrics.meets(motor, MARGIN):
                    found.chosen = trial
                    return found
    return found


def _describe(law, gains, Ts) -> str:
    from .scenario import GAIN_NAMES, GAIN_UNITS
    return ", ".join(f"{g} {getattr(gains, g):.4g} {GAIN_UNITS[g]}" for g in GAIN_NAMES[law]) + \
        f", Ts {Ts:g} s"
