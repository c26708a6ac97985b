"""The sweep's folder: its files, resume after torn writes, refusals of what is not this sweep, the summary."""

import json
import math

import numpy as np
import pytest

from deltactl import sweep
from deltactl.contract import METRIC_KEYS
from deltactl.errors import InvalidInput
from tests.sweep_support import FAST, cli, one_line_error, reference, rows, stub_figure

SERIAL = ("--scheduler", "serial", "--duration", "0.05")


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """An uninterrupted serial sweep of 7 samples x 3 controllers: the reference."""
    out = tmp_path_factory.mktemp("serial")
    return out, reference(out)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A finished sweep of 2 samples x ctc: a folder to resume, refuse or spoil (copy it first)."""
    out = tmp_path_factory.mktemp("small")
    sweep.run_sweep(out, samples=2, controllers="ctc", scheduler="serial", **FAST)
    return out


def copy_of(src, dest):
    dest.mkdir(exist_ok=True)
    for f in src.iterdir():
        (dest / f.name).write_bytes(f.read_bytes())
    return dest


def test_serial_sweep_writes_every_run_and_the_summary(serial):
    out, summary = serial
    assert summary["complete"] and summary["done"] == 7 and summary["new"] == 7
    lines = rows(out)
    assert len(lines) == 7 * 3
    assert [line.split(",")[:2] for line in lines[:3]] == [["0", "ctc"], ["0", "smc"], ["0", "nnsmc"]]
    assert sorted(p.name for p in out.iterdir()) == sorted(sweep.SWEEP_FILES)
    for name in sweep.SWEEP_FILES:
        assert (out / name).stat().st_size > 0
    md = (out / "summary.md").read_text()
    assert "median" in md and "95th percentile" in md and "wins" in md and "Partial" not in md
    wins = [summary["controllers"][c]["win_fraction"] for c in ("ctc", "smc", "nnsmc")]
    assert math.isclose(sum(wins), 1.0)
    stats = summary["controllers"]["nnsmc"]["metrics"]["rms_joint_error_rad"]
    assert stats["p5"] <= stats["median"] <= stats["p95"] <= stats["worst"]
    record = json.loads((out / "sweep.json").read_text())
    assert record["samples"] == 7 and record["seed"] == 0 and record["source_hash"]


def test_torn_truncated_and_spoilt_files_resume_to_the_same_rows(serial, tmp_path, monkeypatch):
    stub_figure(monkeypatch)  # summary.png is drawn (and checked) by the reference sweep
    out, _ = serial
    part = sweep.run_sweep(tmp_path, samples=7, scheduler="serial", batch_size=2, max_batches=1, **FAST)
    assert not part["complete"] and part["done"] == part["new"] == 2
    assert "Partial" in (tmp_path / "summary.md").read_text()
    with open(tmp_path / "samples.csv", "a") as f:  # a write cut short by an interruption
        f.write("5,ctc,0.93,1.1")
    (tmp_path / ".summary.png.x1y2.partial.png").write_bytes(b"")  # a temporary file left by a kill
    again = sweep.run_sweep(tmp_path, samples=7, scheduler="serial", batch_size=2, max_batches=1, **FAST)
    assert again["new"] == 2 and again["done"] == 4
    lines = (tmp_path / "samples.csv").read_text().splitlines(keepends=True)
    dup, lone = lines[1], lines[-1].replace("3,nnsmc", "6,nnsmc")  # a duplicated row, a sample missing two
    (tmp_path / "samples.csv").write_text("".join(lines[:1 + 3 * 3] + [dup, lone]))  # keeps samples 0-2
    s = sweep.run_sweep(tmp_path, samples=7, scheduler="serial", **FAST)
    assert s["complete"] and s["new"] == 4 and rows(tmp_path) == rows(out)
    assert sweep.run_sweep(tmp_path, samples=7, scheduler="serial", **FAST)["new"] == 0
    assert rows(tmp_path) == rows(out)


def test_resume_refuses_other_options(small, tmp_path, monkeypatch):
    stub_figure(monkeypatch)  # summary.png is drawn (and checked) by the reference sweep
    out = copy_of(small, tmp_path / "sw")
    before = (out / "samples.csv").read_text()
    with pytest.raises(InvalidInput, match=r"other options \(seed 0 there, 1 now\)"):
        sweep.run_sweep(out, samples=2, controllers="ctc", seed=1, scheduler="serial", **FAST)
    with pytest.raises(InvalidInput, match="other options"):
        sweep.run_sweep(out, samples=2, controllers="ctc", payload=(0, 0.2), scheduler="serial", **FAST)
    with pytest.raises(InvalidInput, match="would not cover it"):
        sweep.run_sweep(out, samples=1, controllers="ctc", scheduler="serial", **FAST)
    assert (out / "samples.csv").read_text() == before
    s = sweep.run_sweep(out, samples=3, controllers="ctc", scheduler="serial", **FAST)  # more samples: grows
    assert s["new"] == 1 and json.loads((out / "sweep.json").read_text())["samples"] == 3


def test_a_diverging_sample_is_recorded_not_dropped(tmp_path):
    # 1e4 x the paper's disturbance: the state becomes non-finite within 0.05 s for every controller.
    s = sweep.run_sweep(tmp_path, samples=2, controllers="ctc,nnsmc", disturbance_scale="1e4:1e4",
                        scheduler="serial", **FAST)
    table = sweep.read_samples(tmp_path / "samples.csv")
    assert len(table["sample"]) == 4 and table["diverged"].all()
    assert np.all((table["diverged_at_s"] > 0) & (table["diverged_at_s"] < 0.05))
    assert s["no_winner"] == 2 and s["controllers"]["ctc"]["diverged"] == 2
    assert s["controllers"]["ctc"]["metrics"]["rms_joint_error_rad"]["worst"] == math.inf
    assert "diverged" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "summary.png").stat().st_size > 0


def test_summary_counts_divergence_as_worst_and_splits_ties():
    n = len(sweep.CSV_COLUMNS)
    cells = []
    for i, (a, b, div_b) in enumerate([(1.0, 2.0, 0), (3.0, 0.5, 1), (2.0, 2.0, 0), (4.0, 1.0, 0)]):
        for name, v, dv in (("ctc", a, 0), ("smc", b, div_b)):
            c = [i, name] + [1.0] * len(sweep.DRAW_COLUMNS) + [v] * len(METRIC_KEYS) + [dv, 0.1 if dv else math.nan]
            assert len(c) == n
            cells.append(c)
    table = {k: np.array([c[j] for c in cells]) for j, k in enumerate(sweep.CSV_COLUMNS)}
    table["diverged"] = table["diverged"].astype(bool)
    s = sweep.summarize(table, ("ctc", "smc"))
    # ctc wins 0 and 1 (smc diverged), ties 2, loses 3.
    assert s["controllers"]["ctc"]["win_fraction"] == 2.5 / 4
    assert s["controllers"]["smc"]["win_fraction"] == 1.5 / 4
    m = s["controllers"]["smc"]["metrics"]["rms_joint_error_rad"]
    assert m["worst"] == math.inf and m["worst_sample"] == 1 and m["median"] == 2.0
    assert m["p95"] == math.inf and m["p5"] == pytest.approx(1.0 + 0.15 * 1.0)


def test_cli_runs_a_serial_sweep_and_refuses_other_options(capsys, tmp_path, monkeypatch):
    stub_figure(monkeypatch)  # summary.png is drawn (and checked) by the reference sweep
    out = tmp_path / "sw"
    code, stdout, err = cli(capsys, "--samples", 2, "--controllers", "smc", *SERIAL, "--out", out)
    assert code == 0, err
    assert "wins" in stdout and "2 samples (2 run now" in stdout
    assert sorted(p.name for p in out.iterdir()) == sorted(sweep.SWEEP_FILES)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, err = cli(capsys, "--samples", 2, "--controllers", "smc", *SERIAL, "--out", out,
                       "--mass-mismatch", "0.9:1.1")
    one_line_error(code, err, "other options (mass_mismatch [0.7,1.3] there, [0.9,1.1] now)")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("args, message", [
    (["--samples", "0"], "samples=0 must be >= 1"),
    (["--samples", "1.5"], "'1.5' is not an integer"),
    (["--controllers", "ctc,pid"], "unknown controller 'pid'"),
    (["--mass-mismatch", "1.3:0.7"], "lo must not exceed hi"),
    (["--mass-mismatch", "0:1.3"], "values must be > 0"),
    (["--payload=-0.1:0.5"], "values must be >= 0"),
    (["--disturbance-scale=-1:2"], "values must be >= 0"),
    (["--mass-mismatch", "0.7-1.3"], "give a range lo:hi"),
    (["--duration", "0.00015"], "multiple of the step"),
    (["--duration", "inf"], "duration=inf is not finite"),
    (["--scheduler-timeout", "0"], "scheduler timeout=0.0 must be a positive number"),
])
def test_cli_bad_input(capsys, tmp_path, args, message):
    code, _, err = cli(capsys, "--scheduler", "serial", "--out", tmp_path / "sw", *args)
    one_line_error(code, err, message)
    assert not (tmp_path / "sw").exists()


RUN_RESULTS = ["metrics.json", "trajectory.csv", "figure.png", "comparison.json", "ctc/metrics.json"]
OTHER = ["notes.txt", "data/raw.csv", "samples.csv/", ".hidden"]


@pytest.mark.parametrize("entry", [*RUN_RESULTS, "plan.json", *OTHER])
def test_a_folder_that_is_not_a_sweep_is_refused(capsys, tmp_path, entry):
    out = tmp_path / "sw"
    path = out / entry.rstrip("/")
    path.parent.mkdir(parents=True)
    if entry.endswith("/"):
        path.mkdir()
    else:
        path.write_text("{}")
    code, _, err = cli(capsys, "--samples", 1, "--controllers", "ctc", *SERIAL, "--out", out)
    if entry == "plan.json":
        one_line_error(code, err, "holds the results of `deltactl plan`, not a sweep; choose another --out")
    elif entry in RUN_RESULTS:
        one_line_error(code, err, f"holds {entry.split('/')[0]}, results of `deltactl simulate` or `compare`")
    else:
        one_line_error(code, err, "deltactl's sweep did not write; choose another --out")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == sorted(
        {entry.rstrip("/"), *(["data"] if entry.startswith("data/") else []),
         *(["ctc"] if entry.startswith("ctc/") else [])})


@pytest.mark.parametrize("edit, why", [
    (lambda r: r | {"samples": "1e999"}, "samples='1e999' must be an integer"),
    (lambda r: r | {"samples": -3}, "samples=-3 must be >= 1"),
    (lambda r: r | {"samples": "2"}, "samples='2' must be an integer"),
    (lambda r: r | {"seed": None}, "seed=None must be an integer"),
    (lambda r: r | {"controllers": "ctc"}, 'controllers "ctc" is not a list of names'),
    (lambda r: r | {"payload": [1, 0]}, "payload [1,0] is not a range [lo, hi]"),
    (lambda r: {k: v for k, v in r.items() if k not in ("seed", "h")}, "no seed, h"),
    (lambda r: [r], "not a JSON object"),
])
def test_a_mangled_sweep_record_is_one_line(capsys, small, tmp_path, edit, why):
    out = copy_of(small, tmp_path / "sw")
    (out / "sweep.json").write_text(json.dumps(edit(json.loads((out / "sweep.json").read_text()))))
    code, _, err = cli(capsys, "--samples", 2, "--controllers", "ctc", *SERIAL, "--out", out)
    one_line_error(code, err, f"{out / 'sweep.json'} is not a sweep record ({why}); choose another --out")


@pytest.mark.parametrize("text, why", [
    ('{"samples": 1e999', "not JSON"),
    ("", "not JSON"),
    (None, "samples=inf must be a whole number"),
])
def test_a_sweep_record_that_is_not_json_or_infinite(capsys, small, tmp_path, text, why):
    out = copy_of(small, tmp_path / "sw")
    if text is None:
        text = (out / "sweep.json").read_text().replace('"samples": 2', '"samples": 1e999')
        assert "1e999" in text
    (out / "sweep.json").write_text(text)
    code, _, err = cli(capsys, "--samples", 2, "--controllers", "ctc", *SERIAL, "--out", out)
    one_line_error(code, err, f"is not a sweep record ({why})")


def test_samples_without_record_or_with_other_columns_are_refused(capsys, small, tmp_path):
    out = copy_of(small, tmp_path / "a")
    (out / "sweep.json").unlink()
    code, _, err = cli(capsys, "--samples", 2, "--controllers", "ctc", *SERIAL, "--out", out)
    one_line_error(code, err, "holds samples.csv but no sweep.json")
    out = copy_of(small, tmp_path / "b")
    (out / "samples.csv").write_text("t,x,y\n0,1,2\n")
    code, _, err = cli(capsys, "--samples", 2, "--controllers", "ctc", *SERIAL, "--out", out)
    one_line_error(code, err, "does not have the columns of a sweep")
    (tmp_path / "file").write_text("")
    code, _, err = cli(capsys, "--samples", 2, *SERIAL, "--out", tmp_path / "file")
    one_line_error(code, err, "it is a file, not a folder")
