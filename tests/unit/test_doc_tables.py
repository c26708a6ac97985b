"""Committed tables match what their ``make`` target prints, where that is cheap to check.

The README's headline table and docs/study.md's first are ``make study``'s runs (``deltactl
compare``) at three significant figures, and the lock it was made with is the one the environment has.
"""

import importlib.metadata
import json
import re
from pathlib import Path

from deltactl.cli import main
from deltactl.control.controllers import LABELS

ROOT = Path(__file__).resolve().parents[2]
COLUMNS = ("rms_joint_error_rad", "rms_platform_error_m", "max_abs_torque_Nm", "torque_total_variation_Nm")


def _table_after(text, header):
    """The rows (lists of cells) of the Markdown table whose header line starts with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return lines[start], rows


def test_the_readme_headline_table_is_what_make_study_prints(tmp_path, capsys):
    assert main(["compare", "--out", str(tmp_path / "study")]) == 0
    capsys.readouterr()
    table = json.loads((tmp_path / "study" / "comparison.json").read_text())
    head, rows = _table_after((ROOT / "README.md").read_text(), "| controller | rms_joint_error_rad |")
    assert [c.strip() for c in head.strip("|").split("|")][1:] == list(COLUMNS)
    expected = [[LABELS[n], *(f"{table[n][k]:.3g}" for k in COLUMNS)] for n in ("ctc", "smc", "nnsmc")]
    assert rows == expected
    # docs/study.md's first table: the same runs, every metric but the wall time (`make tables`)
    head, rows = _table_after((ROOT / "docs" / "study.md").read_text(), "| controller | rms_joint_error_rad |")
    keys = [c.strip() for c in head.strip("|").split("|")][1:]
    assert len(keys) == 6 and "wall_time_s" not in keys
    assert rows == [[LABELS[n], *(f"{table[n][k]:.3g}" for k in keys)] for n in ("ctc", "smc", "nnsmc")]


def test_the_environment_is_the_lock():
    """The figures come from constraints.txt's versions; a venv that drifted from it would not reproduce them."""
    pinned = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)==(\S+)", line.strip())
        if m:
            pinned[m[1].lower().replace("_", "-")] = m[2]
    for name in ("numpy", "scipy", "casadi", "matplotlib", "sympy"):
        assert name in pinned, name
        assert importlib.metadata.version(name) == pinned[name], name
