"""A model-side failure, then more instances and steps, in one process (tests/test_failure_then_more.py
runs this in its own process, so a crash is a test failure, not a pytest crash):

    python failure_then_more_probe.py <controller fmu>

1. two instances of the test host (conftest.Instance) are alive; the first one's step is
   discarded (a communication step that is not a whole number of samples): its line must
   reach the first one's logger, not the second's;
2. both are freed and collected; then fmpy.simulate_fmu (fmpy's own default callbacks) runs
   the same FMU with steps the FMU discards, so the FMU logs through fmpy's logger proxy;
3. then more instances of the test host, failing and stepping.
Prints JSON: where each line went, and what simulate_fmu raised."""
from __future__ import annotations

import gc
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import Instance   # noqa: E402

from esoservo.servo.paper import TS   # noqa: E402  s, the controller's default sample time


def main(fmu):
    out = {}
    first, second = Instance(fmu, name="first"), Instance(fmu, name="second")
    for inst in (first, second):
        inst.initialize()
    out["discard_status"] = first.step(1.5 * TS)          # not a whole number of samples
    out["first_lines"] = [text for _, _, text in first.messages if "not a whole number" in text]
    out["second_lines"] = [text for _, _, text in second.messages if "not a whole number" in text]
    first.free()
    second.free()
    del first, second, inst
    gc.collect()
    from fmpy import simulate_fmu
    try:
        simulate_fmu(str(fmu), stop_time=0.001, step_size=1.5 * TS, output_interval=1.5 * TS)
        out["simulate"] = "ok"
    except Exception as exc:   # fmpy raises on the Discard: what matters is that nothing crashed
        out["simulate"] = type(exc).__name__
    statuses = []
    for k in range(20):        # more instances, failing and stepping
        inst = Instance(fmu, name=f"more{k}")
        inst.initialize()
        statuses.append([inst.step(TS), inst.step(1.5 * TS)])
        inst.free()
        del inst
        gc.collect()
    out["more"] = statuses
    print(json.dumps(out))


if __name__ == "__main__":
    main(*sys.argv[1:])
