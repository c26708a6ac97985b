"""The report's tables read back cell by cell: each number under its own heading, in its own row.

The page is parsed as a browser's DOM would hold it (``html.parser``), each table into a
header and rows, and each cell compared with the run's own ``metrics.json`` (written by
the run, not by the report) key by key, at the 4 significant digits the page shows.
"""

import json
import shutil
from html.parser import HTMLParser

import pytest

from deltactl.cli import main
from deltactl.contract import METRIC_KEYS
from deltactl.control.controllers import LABELS
from deltactl.visual.report import write_report


class _Tables(HTMLParser):
    """Every ``<table>`` of a page as ``(header cells, [row cells, ...])``, cell text unescaped."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tables, self._cell, self._row = [], None, None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append(([], []))
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr":
            header, rows = self.tables[-1]
            if header:
                rows.append(self._row)
            else:  # the first row: the headings
                header.extend(self._row)

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


def tables(path):
    p = _Tables()
    p.feed(path.read_text(encoding="utf-8"))
    return p.tables


def shown(value):
    """The text a cell shows for a value of ``metrics.json``."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def the_table(path, first):
    found = [(h, rows) for h, rows in tables(path) if h and h[0] == first]
    assert len(found) == 1, [h for h, _ in tables(path)]
    return found[0]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("tables") / "cmp"
    args = ["compare", "--duration", "0.1", "--controllers", "ctc,smc,pd", "--out", str(out)]
    assert main(args) == 0
    return out


def _check_metrics(path, records):
    header, rows = the_table(path, "controller")
    assert header == ["controller", *METRIC_KEYS, "complete"]
    assert [r[0] for r in rows] == list(records)
    for row in rows:
        rec = records[row[0]]
        cells = dict(zip(header, row))
        for key in (*METRIC_KEYS, "complete"):
            assert cells[key] == shown(rec.get(key)), (row[0], key, cells[key], rec.get(key))
    # the metrics differ between columns, so a shifted column could not match by chance
    assert len({rows[0][i] for i in range(1, 1 + len(METRIC_KEYS))}) > len(METRIC_KEYS) - 2


def test_the_comparison_metrics_table_is_each_runs_metrics_json(compared):
    path = write_report(compared, animation=False)
    records = {}
    for name in ("ctc", "smc", "pd"):
        rec = json.loads((compared / name / "metrics.json").read_text())
        records[LABELS[rec["options"]["controller"]]] = rec
    _check_metrics(path, records)


def test_a_run_reports_its_metrics_json_and_options_under_their_names(compared, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(compared / "smc", folder)
    path = write_report(folder, animation=False)
    rec = json.loads((folder / "metrics.json").read_text())
    _check_metrics(path, {"SMC": rec})
    # the options, flattened to dotted names, grouped by their first part, each under its name
    flat = {}

    def walk(d, prefix):
        for k, v in d.items():
            if isinstance(v, dict) and v:
                walk(v, f"{prefix}{k}.")
            else:
                flat[f"{prefix}{k}"] = v

    walk(rec["options"], "")
    seen = {}
    for header, rows in tables(path):
        if header == ["name", "value"]:
            for name, value in rows:
                seen.setdefault(name, []).append(value)
    for key, value in flat.items():
        name = key.split(".", 1)[-1]
        text = ", ".join(shown(v) for v in value) if isinstance(value, list) else shown(value)
        assert text in seen.get(name, []), (key, text, seen.get(name))


def test_options_that_differ_are_each_under_their_runs_column(compared):
    path = write_report(compared, animation=False)
    header, rows = the_table(path, "option")
    runs = {LABELS[n]: json.loads((compared / n / "metrics.json").read_text())["options"]
            for n in ("ctc", "smc", "pd")}
    assert header[1:] == list(runs)
    assert any(r[0] == "controller" for r in rows)
    for row in rows:
        for label, cell in zip(header[1:], row[1:]):
            value = runs[label]
            for part in row[0].split("."):
                value = value.get(part) if isinstance(value, dict) else None
            text = ", ".join(shown(v) for v in value) if isinstance(value, list) else shown(value)
            assert cell == text, (row[0], label, cell, value)
