"""A model-side failure, then more instances and steps in the same process (issue 27's latent
host crash). The cause was in the test host, not in the FMUs: fmpy's logger proxy
(fmpy.logging.addLoggerProxy) keeps ONE static target logger per process, the closure of the
last callbacks registered. tests/conftest.Instance registered a closure per instance, so
(a) every instance's lines went to the logger of the instance made last, and (b) once that
instance was freed and collected, the next FMU line through the proxy (fmpy's own default
callbacks, e.g. fmpy.simulate_fmu, logging the Discard of a step) called a freed closure:
SIGSEGV inside fmi2DoStep. conftest now routes every instance's lines through one closure
that lives as long as the process, by componentEnvironment, over a private copy of fmpy's
proxy (esoservo.cosim.fmpy_adapter.logger_proxy, as our own master does). The probe runs in
its own process: a crash is this test's failure, not pytest's."""
import json
import subprocess
import sys
from pathlib import Path

PROBE = Path(__file__).resolve().parent / "failure_then_more_probe.py"


def test_a_discard_then_fmpy_and_more_instances_in_one_process(fmus):
    r = subprocess.run([sys.executable, "-X", "faulthandler", str(PROBE), str(fmus["ESOController"])],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.returncode, r.stderr[-3000:])
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["discard_status"] == 2                       # fmi2Discard
    assert len(out["first_lines"]) == 1 and "first" in out["first_lines"][0]
    assert out["second_lines"] == []                        # each line reaches its own instance
    # fmpy's default callbacks printed the FMU's Discard line through fmpy's proxy ...
    assert any(line.startswith("[DISCARD]") and "not a whole number" in line for line in r.stdout.splitlines())
    assert out["more"] == [[0, 2]] * 20                     # ... and the process went on
