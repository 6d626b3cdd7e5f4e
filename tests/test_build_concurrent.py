"""Builds are atomic and safe to run twice at once: two `esoservo build` processes into one
folder both succeed, and a reader never sees a half-written FMU (what a run started during
a build would load)."""
import os
import subprocess
import sys
import threading
import zipfile

from esoservo.build import ROOT, build_fmu

MODELS = ("DCMotor.fmu", "ESOController.fmu", "Trajectory.fmu")


def test_two_builds_at_once_into_one_folder_and_a_reader_during_them(tmp_path):
    dest = tmp_path / "fmus"
    build_fmu("DCMotor", dest, native=False)       # a previous build the reader opens
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    leftover = dest / f".DCMotor.fmu.{dead}.0badc0de.part"   # a SIGKILLed build's
    leftover.write_bytes(b"half")

    seen, bad, stop = [], [], threading.Event()

    def reader():
        while not stop.is_set():
            try:
                with zipfile.ZipFile(dest / "DCMotor.fmu") as z:
                    if z.testzip() is not None or "modelDescription.xml" not in z.namelist():
                        bad.append("corrupt member")
                    seen.append(len(z.namelist()))
            except (zipfile.BadZipFile, OSError, EOFError) as e:
                bad.append(repr(e))

    thread = threading.Thread(target=reader)
    thread.start()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    builds = [subprocess.Popen([sys.executable, "-m", "esoservo.cli", "build", "--fmi", "both",
                                "--dest", str(dest)], cwd=ROOT, env=env, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outputs = [b.communicate(timeout=300) for b in builds]
    stop.set()
    thread.join()
    for b, (out, err) in zip(builds, outputs):
        assert b.returncode == 0, err
        assert out.count("built ") == 6
    assert bad == [] and len(seen) > 10
    names = sorted(os.listdir(dest))
    assert names == sorted(list(MODELS) + [m.replace(".fmu", "_fmi3.fmu") for m in MODELS])
    for name in names:
        with zipfile.ZipFile(dest / name) as z:
            assert z.testzip() is None
