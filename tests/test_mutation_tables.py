"""benchmarks/mutation.py's table of equivalent C mutants stays true to the files it names
(fast, no mutation tool needed): each entry's kind is one of EQUIVALENT_C_KINDS and documented
in mutation_equivalents.md, and each entry's line still holds the code it is a mutant of (one
small edit away): an edit that moved the line would silently make the entry a survivor again."""
import importlib.util
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("mutation_script", REPO / "benchmarks" / "mutation.py")
MUTATION = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(MUTATION)
ENTRIES = [(source, key, kind) for source, table in MUTATION.EQUIVALENT_C.items() for key, kind in table.items()]


def _tokens(text: str) -> list[str]:
    return re.findall(r"[A-Za-z_]\w*|\d+\.?\d*(?:[eE][-+]?\d+)?|\S", text)


def test_every_kind_is_defined_used_and_documented():
    used = {kind for _, _, kind in ENTRIES}
    assert used == set(MUTATION.EQUIVALENT_C_KINDS)
    doc = (REPO / "benchmarks" / "mutation_equivalents.md").read_text()
    assert [k for k in MUTATION.EQUIVALENT_C_KINDS if f"* `{k}`:" not in doc] == []


@pytest.mark.parametrize("source,key,kind", ENTRIES, ids=[f"{s.split('/')[-1]}:{k.split(':')[0]}" for s, k, _ in ENTRIES])
def test_each_entry_is_a_small_edit_of_its_line(source, key, kind):
    at, _, mutated = key.partition(": ")
    lines = (REPO / source).read_text().splitlines()
    assert 1 <= int(at) <= len(lines), (source, at)
    original, changed = _tokens(lines[int(at) - 1].split("//")[0]), _tokens(mutated)
    if mutated.startswith("/*") and mutated.endswith("*/"):   # the line commented out: it is the line
        assert _tokens(mutated[2:-2]) == original, (source, key, lines[int(at) - 1])
        return
    assert original != changed, (source, key)                # a mutant, not the code itself
    # one contiguous edit (universalmutator changes one place): what is around it is the line's
    prefix = next((i for i, (x, y) in enumerate(zip(original, changed)) if x != y), min(len(original), len(changed)))
    suffix = next((i for i, (x, y) in enumerate(zip(original[::-1], changed[::-1])) if x != y),
                  min(len(original), len(changed)))
    kept = min(prefix + suffix, min(len(original), len(changed)))
    assert kept >= 2 and kept >= 0.3 * len(original), (source, key, lines[int(at) - 1])
