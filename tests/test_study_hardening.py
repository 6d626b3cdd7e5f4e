"""esoservo study against hostile input: huge studies refused before anything is expanded, stored
points that cannot be read moved aside and run again, a --scheduler that is not a Dask scheduler,
two studies on one --out, and every mistake of a study file in one go."""
import http.server
import json
import resource
import subprocess
import sys
import threading

import pytest

from esoservo import study as st
from conftest import python_fmus
from conftest import REPO as ROOT
from esoservo.cosim import ConfigurationError
from esoservo.cosim.outdir import OutputFolder
from conftest import FMUS
from test_study import TINY, quiet, rows, write_study


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def cli(*args, timeout=120, memory=None):
    """`esoservo ...` in a child process (optionally under an address-space limit, bytes)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    return subprocess.run([sys.executable, "-m", "esoservo.cli", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limit if memory else None)


def error_lines(done):
    return [x for x in done.stderr.splitlines() if x.strip()]


# --- the size of a study is known before anything is expanded ---------------------------------

HUGE = {
    "linspace": '[[factor]]\nname = "m"\nkey = "plant.m"\n'
                'linspace = { start = 0.01, stop = 0.03, count = 1000000000 }\n',
    "product": ''.join(f'[[factor]]\nname = "{n}"\nkey = "plant.{n}"\n'
                       f'linspace = {{ start = {a}, stop = {b}, count = 40000 }}\n'
                       for n, a, b in (("m", 0.01, 0.03), ("B", 5.0, 20.0))),
    "samples": '[random]\nsamples = 1000000000\n[[factor]]\nname = "m"\nkey = "plant.m"\n'
               'uniform = { low = 0.016, high = 0.024 }\n',
}


@pytest.mark.parametrize("kind", HUGE)
def test_a_huge_study_is_one_line_not_a_memory_error(tmp_path, kind):
    # 2 GiB of address space: a billion floats (8 GB) or 1.6e9 points cannot be made in it
    done = cli("study", write_study(tmp_path, HUGE[kind]), "--out", tmp_path / "out",
               "--workers", "0", memory=2 << 30)
    lines = error_lines(done)
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "over the limit of 1,000,000" in lines[0] and "--max-points" in lines[0]
    assert not (tmp_path / "out").exists()


def test_the_count_comes_before_the_expansion_and_max_points_raises_it(tmp_path, monkeypatch):
    path = write_study(tmp_path, TINY)    # 2 values x 2 laws = 4 points

    def no_expansion(*_):
        raise AssertionError("expanded a study over the limit")
    with monkeypatch.context() as m:
        m.setattr(st.loader, "expand", no_expansion)
        with pytest.raises(st.StudyError, match=r"4 points \(w0: 2 x law: 2\) are over the limit of 3"):
            st.load_study(path, max_points=3)
    assert len(st.load_study(path, max_points=4).points) == 4
    done = cli("study", path, "--out", tmp_path / "out", "--workers", "0", "--max-points", "3")
    assert done.returncode == 2 and "over the limit of 3" in done.stderr
    sobol = write_study(tmp_path, SOBOL.replace("samples = 4", "samples = 1024"), "sobol.toml")
    with pytest.raises(st.StudyError, match=r"10,240 points .* over the limit of 10,000"):
        st.load_study(sobol, max_points=10_000)   # Saltelli: N (2D + 2) rows, D = 4


SOBOL = """
design = "sobol"
[set]
"simulation.stop_time" = 0.2
[random]
samples = 4
seed = 3
""" + "".join(f'[[factor]]\nname = "{n}"\nkey = "plant.{n}"\nuniform = {{ low = {a}, high = {b} }}\n'
              for n, a, b in (("m", 0.016, 0.024), ("B", 8.0, 12.0), ("kf", 4.0, 6.0),
                              ("l1", 0.08, 0.12)))


# --- a stored point that cannot be used -------------------------------------------------------

def test_unreadable_and_wrong_shape_points_are_moved_aside_and_run_again(tmp_path, capsys):
    s = st.load_study(write_study(tmp_path, TINY))
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    good = {p.key: json.loads((out / "runs" / f"{p.key}.json").read_text())["metrics"]
            for p in s.points}
    bad = {s.points[0].key: b"\x8f\xff garbage \x00\x91" * 10,       # not UTF-8
           s.points[1].key: b"[1, 2, 3]\n",                          # JSON, not an object
           s.points[2].key: json.dumps({"status": "ok", "overrides": s.points[2].overrides,
                                        "metrics": "fast"}).encode(),  # metrics not an object
           s.points[3].key: b'{"status": "ok", "metrics": {'}         # cut short
    for key, data in bad.items():
        (out / "runs" / f"{key}.json").write_bytes(data)
    capsys.readouterr()
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    err = [x for x in capsys.readouterr().err.splitlines() if "moved to" in x]
    assert len(err) == 4, err
    for key, data in bad.items():
        line = next(x for x in err if f"{key}.json:" in x)
        assert (out / "runs-aside" / f"{key}.json").read_bytes() == data   # kept for a look
        assert "the point runs again" in line
    assert any("not UTF-8" in x for x in err) and any("not an object" in x for x in err)
    assert any("not valid JSON" in x for x in err)
    assert [r["status"] for r in rows(out)] == ["ok"] * 4
    for key, metrics in good.items():   # the same numbers as the first run
        assert json.loads((out / "runs" / f"{key}.json").read_text())["metrics"] == metrics
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    assert "moved to" not in capsys.readouterr().err     # once


# --- --scheduler at something that is not a Dask scheduler ------------------------------------

@pytest.fixture
def http_server():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def test_a_scheduler_address_that_is_an_http_server_is_one_line_within_the_timeout(tmp_path, http_server):
    # the old code waited forever: the subprocess's timeout would end the test
    address = f"tcp://127.0.0.1:{http_server}"
    done = cli("study", write_study(tmp_path, TINY), "--out", tmp_path / "out",
               "--scheduler", address, timeout=90)
    lines = error_lines(done)
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    from esoservo.study.cluster import CONNECT_TIMEOUT
    assert address in lines[0] and f"within {CONNECT_TIMEOUT:g} s" in lines[0] and "HTTP server" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["http://127.0.0.1:8786", "ftp://x:1", "tcp://"])
def test_an_address_dask_does_not_accept_is_one_line_exit_2(tmp_path, capsys, address, monkeypatch):
    from esoservo.cli import main
    monkeypatch.setattr(st.cluster, "CONNECT_TIMEOUT", 2.0)
    rc = main(["study", str(write_study(tmp_path, TINY)), "--out", str(tmp_path / "out"),
               "--scheduler", address])
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert rc == 2 and len(err) == 1 and address in err[0], err
    assert not (tmp_path / "out").exists()


# --- two studies on one --out ------------------------------------------------------------------

def test_a_second_study_on_a_folder_in_use_is_refused_before_any_point(tmp_path, monkeypatch):
    path = write_study(tmp_path, TINY)
    out = tmp_path / "out"
    with OutputFolder(out) as first:    # a live run holds the folder's lock
        first.begin()
        done = cli("study", path, "--out", out, "--workers", "0")
        lines = error_lines(done)
        assert done.returncode == 2 and "in use by another run" in lines[-1], done.stderr
        assert not (out / "runs").exists()
        ran = []
        monkeypatch.setattr(st.runner, "run_point", lambda *a: ran.append(a))
        with pytest.raises(ConfigurationError, match="in use by another run"):
            st.run_study(st.load_study(path), out, workers=0, progress=False, log=quiet)
        assert ran == []
    monkeypatch.undo()
    st.run_study(st.load_study(path), out, workers=0, progress=False, log=quiet)   # free again
    assert [r["status"] for r in rows(out)] == ["ok"] * 4


# --- every mistake of a study file at once ---------------------------------------------------

def test_every_mistake_of_a_study_file_is_reported_at_once(tmp_path):
    path = write_study(tmp_path, """
timout = 60
combine = "zipped"
[[factor]]
name = "w0"
key = "controller.W0"
values = [500.0]
[[factor]]
name = "m"
key = "plant.m"
values = [-0.02]
[[factor]]
name = "law"
[factor.levels.PID]
"controller.law" = 0.5
[metrics]
signals = { "plant.omega" = ["rms", "median"] }
[figures]
metrics = ["rms_z1_after_5", "max_abs_z1"]
[spec]
max_abs_z1 = "small"
""")
    done = cli("study", path, "--out", tmp_path / "out", "--workers", "0")
    lines = error_lines(done)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    expected = ["unknown key 'timout'", "did you mean timeout", "combine: unknown 'zipped'",
                "controller.W0", "did you mean controller.w0", "outside the accepted range",
                "controller.law: Integer variable needs an integer", "metrics.signals.plant.omega",
                "figures.metrics", "did you mean rms_z1_after_5s", "spec.max_abs_z1"]
    for text in expected:
        assert any(text in x for x in lines), (text, lines)
    assert len(lines) == 8 and all(x.startswith(f"esoservo: error: {path}: ") for x in lines), lines
    assert not (tmp_path / "out").exists()
