"""Guards of every `esoservo run` with our ESOController (issue 15, item 4), kept out of the
generic master (in runs/: running our scenarios): the communication step checked against the controller's Ts before the run,
and warnings in metrics.json from the recorded u and beta_hat.

`step_problems(scenario)` -> one line per ESOController instance whose step is not a whole
number of its samples, naming simulation.step_size and step_multiple with working values.
`GuardSink(scenario)` is a sink of esoservo.cosim.simulate; `warnings()` after the run.
"""
from __future__ import annotations

import math

from esoservo.controller_fmu import interface as controller

CHATTER_SHARE = 0.01     # 1, mean |du| above this share of the voltage range warns
GROWTH_SHARE = 0.01      # 1, beta_hat rising by more than this share over the last 10 % warns


def _controllers(scenario):
    """(name, {variable: value}) of each instance of our ESOController, defaults filled in."""
    start = {v.name: v.start for v in controller.VARIABLES}
    for name, spec in scenario.system.instances.items():
        md = getattr(spec, "model_description", None)
        if getattr(md, "modelName", None) != controller.MODEL_NAME:
            continue
        values = dict(start)
        values.update(spec.parameters or {})
        yield name, spec, values


def step_problems(scenario) -> list[str]:
    step = scenario.settings.get("step_size")
    out = []
    if not step:
        return out
    for name, spec, values in _controllers(scenario):
        Ts = float(values["Ts"])
        dt = step * spec.step_multiple
        if not (Ts > 0 and math.isfinite(Ts)) or controller.samples_in(dt, Ts) is not None:
            continue
        multiple = dt / step
        fit = round(Ts / step) if Ts >= step else None
        hint = (f"simulation.step_size = {Ts:g} s, or step_multiple = {fit} with this step"
                if fit and controller.samples_in(fit * step, Ts) else f"simulation.step_size = {Ts:g} s")
        out.append(f"instances.{name}: its communication step simulation.step_size x step_multiple "
                   f"= {step:g} s x {multiple:g} = {dt:g} s is not a whole number of its samples "
                   f"Ts = {Ts:g} s; use {hint} (--set simulation.step_size=... or "
                   f"--set {name}.step_multiple=...)")
    return out


class GuardSink:
    """Streams u and beta_hat of the first ESOController the run records."""

    def __init__(self, scenario):
        self.ready = False
        found = next(iter(_controllers(scenario)), None)
        if found is None:
            return
        self.name, _, values = found
        self.saturate = bool(values["saturate"])
        self.limits = (float(values["u_min"]), float(values["u_max"]))
        start = float(scenario.settings.get("start_time", 0.0))
        stop = float(scenario.settings["stop_time"])
        self.tail_from = start + 0.9 * (stop - start)

    def open(self, columns, kinds):
        if not hasattr(self, "name"):
            return
        u, b = f"{self.name}.u", f"{self.name}.beta_hat"
        self.iu = columns.index(u) if u in columns else None
        self.ib = columns.index(b) if b in columns else None
        self.rows = self.at_limit = 0
        self.sum_abs_du, self.last_u = 0.0, None
        self.b_tail_first = self.b_last = None
        self.ready = True

    def write(self, block):
        if not self.ready or len(block) == 0:
            return
        import numpy as np
        self.rows += len(block)
        if self.iu is not None:
            u = block[:, self.iu]
            if self.saturate:
                self.at_limit += int(np.sum((u <= self.limits[0]) | (u >= self.limits[1])))
            if self.last_u is not None:
                self.sum_abs_du += abs(float(u[0]) - self.last_u)
            self.sum_abs_du += float(np.sum(np.abs(np.diff(u))))
            self.last_u = float(u[-1])
        if self.ib is not None:
            tail = block[:, 0] >= self.tail_from
            if tail.any():
                if self.b_tail_first is None:
                    self.b_tail_first = float(block[tail, self.ib][0])
                self.b_last = float(block[-1, self.ib])

    def warnings(self) -> list[str]:
        if not self.ready or self.rows < 2:
            return []
        out = []
        if self.iu is not None and self.saturate and self.at_limit:
            out.append(f"{self.name}.u at its limit in {self.at_limit / self.rows:.1%} of the samples")
        if self.iu is not None:
            chatter = self.sum_abs_du / (self.rows - 1)
            span = self.limits[1] - self.limits[0]
            if chatter > CHATTER_SHARE * span:
                out.append(f"{self.name}.u chatters: mean |u_k - u_(k-1)| = {chatter:.3g} V, above "
                           f"{CHATTER_SHARE:.0%} of the {span:g} V range (sensor noise or "
                           "quantization through alpha and w0; see docs/your_motor.md)")
        if self.b_tail_first is not None and self.b_last is not None:
            rise = self.b_last - self.b_tail_first
            if rise > GROWTH_SHARE * max(abs(self.b_last), 1e-12):
                out.append(f"{self.name}.beta_hat still growing over the last 10 % of the run "
                           f"({self.b_tail_first:.4g} to {self.b_last:.4g} rad/s2): the adaptation "
                           "grows without bound under noise or quantization with the paper's law; set the "
                           "controller's beta_leakage [1/s] or beta_dead_zone [rad] (docs/your_motor.md)")
        return out
