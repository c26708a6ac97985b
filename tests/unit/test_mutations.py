"""``tools/mutate.py`` (``make mutate``) still applies to the code as it is.

``make mutate`` takes minutes, so it is not part of ``make test``; what can rot silently
between its runs, a pattern the code no longer holds or a test that was renamed, is checked
here: each pattern occurs exactly once in its file and each named test exists.
"""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("mutate", ROOT / "tools" / "mutate.py")
mutate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mutate)


@pytest.mark.parametrize("m", mutate.MUTATIONS, ids=lambda m: m.key)
def test_each_mutation_applies_once_and_names_real_tests(m):
    text = (ROOT / m.file).read_text()
    n = text.count(m.old)
    assert n == 1, f"mutation {m.key}: its pattern occurs {n} times in {m.file}"
    assert m.new != m.old
    for node in m.tests:
        path, _, name = node.partition("::")
        assert (ROOT / path).is_file(), f"mutation {m.key}: no test file {path}"
        if name:
            assert re.search(rf"(?m)^def {re.escape(name)}\(", (ROOT / path).read_text()), \
                f"mutation {m.key}: no test {name} in {path}"


def test_mutation_keys_are_unique():
    keys = [m.key for m in mutate.MUTATIONS]
    assert len(keys) == len(set(keys))
