"""tune's FMUs (tune/scenario.ensure_fmus) follow the one rule of a run's first use
(build/stamp.on_use): built when missing, rebuilt when stale (stamped by us from other
sources), a file without our stamp left alone (the user's own)."""
import json

from esoservo.build import stamp
from esoservo.tune.scenario import MODELS, ensure_fmus, fmu_path


def test_missing_built_stale_rebuilt_the_users_own_left_alone(tmp_path):
    folder = ensure_fmus(tmp_path / "fmus", native=False)
    fmus = {m: fmu_path(folder, m, False) for m in MODELS}
    assert all(stamp.state(f, "python") == "current" for f in fmus.values())
    stale, own = fmus["DCMotor"], fmus["Trajectory"]
    record = json.loads(stamp.stamp_path(stale).read_text())
    stamp.stamp_path(stale).write_text(json.dumps(dict(record, sources="0" * 64)))   # built from other sources
    assert stamp.state(stale, "python") == "stale"
    stamp.stamp_path(own).unlink()
    own_bytes = own.read_bytes()
    ensure_fmus(folder, native=False)
    assert stamp.state(stale, "python") == "current"
    assert stamp.state(own, "python") == "unstamped" and own.read_bytes() == own_bytes
