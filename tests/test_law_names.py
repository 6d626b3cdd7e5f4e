"""The laws are a list (controller_fmu/laws/__init__.py): product code names a law only in that
list and in the law's own files (its module controller_fmu/laws/<key>.py, its C
controller_fmu/c/<key>.c, its tune object esoservo/tune/laws/<key>.py, its scenarios); all else
derives from the list. A scenario file's name (case1_<key>) counts as the scenario's, and a
lower-case pid that is a process id is no law."""
from __future__ import annotations

import re
from pathlib import Path

from esoservo.controller_fmu.laws import LAWS

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("esoservo", "controller_fmu", "plant_fmu", "trajectory_fmu", "scenarios")
NAMES = re.compile(r"(?<![A-Za-z0-9])(" + "|".join(law.key for law in LAWS) + r")(?![A-Za-z0-9])",
                   re.IGNORECASE)
SCENARIO_FILE = re.compile(r"case\d+_(" + "|".join(law.key for law in LAWS) + r")\b")
PROCESS_ID = re.compile(r"getpid|process\.pid|<pid>|\(pid\b|\bpid\s*(:|<=|==|exists)")


def allowed_files() -> set[Path]:
    files = {REPO / "controller_fmu" / "laws" / "__init__.py"}
    for law in LAWS:
        files |= {REPO / "controller_fmu" / "laws" / f"{law.key}.py",
                  REPO / "controller_fmu" / "c" / f"{law.key}.c",
                  REPO / "esoservo" / "tune" / "laws" / f"{law.key}.py"}
    return files


def product_files():
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*")):
            if path.suffix in (".py", ".c", ".h") and "__pycache__" not in path.parts:
                yield path


def law_names_in(text: str) -> list[tuple[int, str]]:
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        line = SCENARIO_FILE.sub("", line)
        for match in NAMES.finditer(line):
            if match.group(1) == "pid" and PROCESS_ID.search(line):
                continue
            found.append((number, line.strip()))
    return found


def test_law_names_appear_only_in_the_law_list_and_the_laws_own_files():
    allowed = allowed_files()
    assert all(path.is_file() for path in allowed), sorted(p for p in allowed if not p.is_file())
    found = [f"{path.relative_to(REPO)}:{n}: {line}" for path in product_files() if path not in allowed
             for n, line in law_names_in(path.read_text(encoding="utf-8"))]
    assert not found, "a law named outside its own files; derive it from laws.LAWS:\n" + "\n".join(found)


def test_the_grep_sees_a_law_name_in_any_case_and_inside_identifiers():
    """The check can fail: each spelling a law name may take is found, a process id is not."""
    for text in ("if law == 'OFCESO':", "LAW_PID", "ladrc_output(c)", "x = Dofc()", "--law pid",
                 "pid_gains = 1"):
        assert law_names_in(text), text
    for text in ("os.kill(process.pid, 0)", "cosim-<kind>-<pid>-*", "rapid", "scenarios/case1_pid.toml",
                 "a law's key"):
        assert not law_names_in(text), text
