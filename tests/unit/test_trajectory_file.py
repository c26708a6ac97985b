"""CSV trajectories: columns by header, encodings, refused files, fidelity of the fit, large files."""

import logging
import time

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from deltactl.errors import InvalidInput, InvalidType
from deltactl.simulation import smoothing
from deltactl.simulation import trajectory_csv as trajectory_file
from deltactl.simulation.joint_reference import joint_reference
from deltactl.simulation.smoothing import natural_spline as _natural
from deltactl.simulation.trajectories import PaperCircle, Trajectory
from deltactl.simulation.trajectory_csv import CsvTrajectory, read_trajectory_csv

CIRCLE = PaperCircle()  # x = 0.3 (1 - cos 2 pi t), y = 0.3 sin 2 pi t, z = 0.7


def _text(rows, header="t,x,y,z"):
    body = "\n".join(",".join(v if isinstance(v, str) else repr(float(v)) for v in r) for r in rows)
    return (header + "\n" if header is not None else "") + body + ("\n" if len(rows) else "")


def _write(path, rows, header="t,x,y,z", encoding="utf-8"):
    path.write_bytes(_text(rows, header).encode(encoding))
    return path


def _circle(n=2001, rate=1000.0):
    t = np.arange(n) / rate
    return t, np.column_stack([t, CIRCLE(t)[0]])


def _refused(path, *words, **kw):
    """The one-line InvalidInput the file gets; it names the file and holds ``words``."""
    with pytest.raises(InvalidInput) as e:
        CsvTrajectory(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


# --- fidelity -------------------------------------------------------------------------------

# Measured on the circle at 1 kHz (2001 rows, 17 digits): 1.1e-12 m at the samples; between
# them 2.5e-12 m, 1.5e-8 m/s, 5.1e-5 m/s^2 (the cubic's h^2 f''''/12 = 3.9e-5 inside).
TOLERANCE = {"points": 1e-11, "x": 3e-11, "dx": 1.5e-7, "ddx": 5e-4}


def _errors(traj, t):
    """Worst errors of ``traj``: at the CSV's points, and against the analytic circle at and between them."""
    tt = np.concatenate([t, t[:-1] + 0.5 * (t[1] - t[0])])
    errs = [float(np.max(np.abs(a - b))) for a, b in zip(traj(tt), CIRCLE(tt))]
    return {"points": float(np.max(np.abs(traj(t)[0] - CIRCLE(t)[0]))), "x": errs[0], "dx": errs[1], "ddx": errs[2]}


def _assert_faithful(traj, t):
    errs = _errors(traj, t)
    for k, tol in TOLERANCE.items():
        assert errs[k] <= tol, (k, errs[k], tol)
    return errs


def test_fit_passes_through_the_csv_points_and_has_the_analytic_derivatives(tmp_path, measured):
    t, rows = _circle()
    traj = CsvTrajectory(_write(tmp_path / "c.csv", rows))
    errs = _assert_faithful(traj, t)
    for k, unit in (("points", "m"), ("x", "m"), ("dx", "m/s"), ("ddx", "m/s^2")):
        measured(f"CSV circle at 1 kHz, fit vs {'CSV points' if k == 'points' else 'analytic ' + k}", errs[k], unit)
    np.testing.assert_allclose(traj(0.0)[2], [[0.3 * (2 * np.pi) ** 2, 0, 0]], atol=5e-4)  # not 0 at the end


@pytest.mark.parametrize("lam", [1e-12, 1e-3])  # 1000 times GCV's choice (1e-15 s^3), and far more
def test_an_over_smoothed_fit_fails_the_fidelity_check(tmp_path, lam):
    t, rows = _circle()
    path = _write(tmp_path / "c.csv", rows)
    with pytest.raises(AssertionError):  # measured at lam = 1e-12: 1.1e-9 m off its points
        _assert_faithful(CsvTrajectory(path, lam=lam), t)


def test_joint_reference_from_the_csv_is_that_of_the_circle(robot, tmp_path):
    t, rows = _circle()
    traj = CsvTrajectory(_write(tmp_path / "c.csv", rows))
    tt = np.linspace(0, 2, 40001)  # every RK4 half step of the study
    a, b = joint_reference(robot, traj, tt), joint_reference(robot, CIRCLE, tt)
    # measured: 8.4e-12 rad, 4.4e-8 rad/s, 2.7e-4 rad/s^2
    for name, tol in (("theta", 1e-10), ("dtheta", 5e-7), ("ddtheta", 3e-3)):
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) < tol, name


class _Splines(Trajectory):
    def __init__(self, splines):
        self.splines = splines

    def __call__(self, t):
        return tuple(np.column_stack([s(t, nu=k) for s in self.splines]) for k in (0, 1, 2))


def test_scipy_gcv_spline_fails_it_and_the_fit_here_does_not(tmp_path):
    """make_smoothing_spline(lam=None) over-smooths 501 exact rows at 1 kHz: 0.83 mm off with scipy
    1.14-1.17 on numpy 2.2-2.4 here, 6 cm with an earlier build (its GCV search of lam is
    ill-conditioned); the fit here passes within 1e-11 m."""
    t, rows = _circle(501)
    old = _Splines([make_smoothing_spline(t, rows[:, i]) for i in (1, 2, 3)])
    assert _errors(old, t)["points"] > 1e-4
    _assert_faithful(CsvTrajectory(_write(tmp_path / "c.csv", rows)), t)


@pytest.mark.parametrize("lam", [1e-12, 1e-9, 1e-6])
def test_natural_spline_equals_scipy_for_a_given_lam(rng, lam):
    t = np.arange(300) / 1000.0
    y = np.sin(5 * t) + rng.normal(0, 1e-3, t.size)
    s = make_smoothing_spline(t, y, lam=lam)
    g, gam = _natural(t, y[None], [lam / 1e-9])
    np.testing.assert_allclose(g[0], s(t), rtol=0, atol=1e-11)
    np.testing.assert_allclose(gam[0] / 1e-6, s(t, nu=2), rtol=0, atol=1e-5 * np.max(np.abs(s(t, nu=2))))


@pytest.mark.parametrize("n", [2001, 12001])  # the whole file, and windows of it, choose the smoothing
def test_noise_is_smoothed(tmp_path, rng, n, measured):
    t, rows = _circle(n)
    noisy = rows + np.column_stack([0 * t, rng.normal(0, 1e-4, (n, 3))])
    traj = CsvTrajectory(_write(tmp_path / "n.csv", noisy))
    x, _, ddx = traj(t)
    rms = float(np.sqrt(np.mean((x - CIRCLE(t)[0]) ** 2)))
    measured(f"CSV circle + 1e-4 m noise, {n} rows: rms fit error", rms, "m")
    assert rms < 4e-5  # measured 2.0e-5 m (2001 rows) and 1.5e-5 m (12001 rows): a fifth of the noise
    assert np.sqrt(np.mean((ddx - CIRCLE(t)[2]) ** 2)) < 1.0  # the noise's own ddx is 1e-4 / dt^2 = 100 m/s^2
    assert np.all(traj.lam[:2] > 1e-9) and np.all(traj.lam[:2] < 1e-3)


def test_clean_file_is_interpolated(tmp_path):
    t, rows = _circle(200)
    traj = CsvTrajectory(_write(tmp_path / "c.csv", rows))
    np.testing.assert_allclose(traj.lam / traj.dt**3, smoothing.MU_GRID[0])
    np.testing.assert_allclose(traj(t)[0], rows[:, 1:], rtol=0, atol=1e-11)


# --- columns --------------------------------------------------------------------------------


def test_swapped_columns_give_the_right_axes(tmp_path):
    t, rows = _circle(100)
    swapped = rows[:, [0, 2, 1, 3]]
    traj = CsvTrajectory(_write(tmp_path / "s.csv", swapped, header="t,y,x,z"))
    np.testing.assert_allclose(traj(t)[0], rows[:, 1:], atol=1e-11)


def test_header_case_spaces_quotes_and_extra_columns(tmp_path):
    t, rows = _circle(100)
    planner = "t,x,y,z,theta1,theta2,theta3,dtheta1,dtheta2,dtheta3,ddtheta1,ddtheta2,ddtheta3,u1,u2,u3"
    wide = np.column_stack([rows, np.ones((100, 12))])
    for header, data in ((planner, wide), (' "Z" , T,label, X ,y', [[r[3], r[0], "pick", r[1], r[2]] for r in rows]),
                         ("# t,x,y,z", rows)):
        traj = CsvTrajectory(_write(tmp_path / "h.csv", data, header=header))
        np.testing.assert_allclose(traj(t)[0], rows[:, 1:], atol=1e-11)


def test_missing_column_is_named(tmp_path):
    _, rows = _circle(100)
    _refused(_write(tmp_path / "m.csv", rows[:, :3], header="t,x,y"), "no column z", "t,x,y,z")
    _refused(_write(tmp_path / "m.csv", rows, header="time,x,y,z"), "no column t")
    _refused(_write(tmp_path / "m.csv", rows, header="t,x,x,z"), "no column y")
    _refused(_write(tmp_path / "m.csv", np.column_stack([rows, rows[:, 1]]), header="t,x,y,z,x"), "x twice")


def test_header_that_is_neither_numbers_nor_names(tmp_path):
    _, rows = _circle(100)
    _refused(_write(tmp_path / "h.csv", rows, header="time,pos_a,pos_b,pos_c"), "neither numbers nor a header")
    _refused(_write(tmp_path / "h.csv", rows[1:], header="0.0,0.0,0.0,0.7x"), "neither numbers nor a header")


def test_file_without_header_is_read_as_txyz_and_says_so(tmp_path, caplog):
    t, rows = _circle(100)
    path = _write(tmp_path / "n.csv", rows, header=None)
    with caplog.at_level(logging.INFO, logger="deltactl.simulation.trajectories"):
        traj = CsvTrajectory(path)
    assert len(read_trajectory_csv(path)[0]) == 100
    np.testing.assert_allclose(traj(t)[0], rows[:, 1:], atol=1e-11)
    rec = [r for r in caplog.records if r.name == "deltactl.simulation.trajectories"]
    assert len(rec) == 1 and rec[0].levelno == logging.INFO and "no header" in rec[0].getMessage()


# --- encodings ------------------------------------------------------------------------------


@pytest.mark.parametrize("header", ["t,x,y,z", None])
@pytest.mark.parametrize("encoding", ["utf-8-sig", "utf-16", "utf-16-le", "utf-16-be"])
def test_byte_order_marks_are_decoded(tmp_path, encoding, header):
    _, rows = _circle(50)
    text = _text(rows, header)
    data = text.encode(encoding)
    if encoding in ("utf-16-le", "utf-16-be"):  # with an explicit byte-order mark
        data = "\ufeff".encode(encoding) + data
    (tmp_path / "e.csv").write_bytes(data)
    t, xyz = read_trajectory_csv(tmp_path / "e.csv")
    assert len(t) == 50  # the first row is not taken for a header
    np.testing.assert_array_equal(np.column_stack([t, xyz]), rows)


def test_other_encodings_are_refused_with_what_to_do(tmp_path):
    _, rows = _circle(50)
    latin1 = _write(tmp_path / "l.csv", np.column_stack([rows, rows[:, :1]]), header="t,x,y,z,durée",
                    encoding="latin-1")
    _refused(latin1, "not UTF-8", "line 1", "save it as UTF-8")
    (tmp_path / "w.csv").write_bytes(_text(rows).encode("utf-16-le"))  # UTF-16 without a byte-order mark
    _refused(tmp_path / "w.csv", "NUL bytes", "save it as UTF-8")
    (tmp_path / "u.csv").write_bytes(_text(rows).encode("utf-32"))
    _refused(tmp_path / "u.csv", "UTF-32", "save it as UTF-8")
    (tmp_path / "b.csv").write_bytes(b"\xff\xfe" + b"t\x00,\x00\x00\xd8")  # a BOM, then an unpaired surrogate
    _refused(tmp_path / "b.csv", "byte-order mark", "save it as UTF-8")


def test_crlf_and_blank_lines(tmp_path):
    _, rows = _circle(50)
    (tmp_path / "r.csv").write_bytes(("\r\n" + _text(rows).replace("\n", "\r\n\r\n  \r\n")).encode())
    np.testing.assert_array_equal(read_trajectory_csv(tmp_path / "r.csv")[1], rows[:, 1:])


# --- refused files --------------------------------------------------------------------------


def _rows_with(k, cell, col=1, n=20):
    rows = [[repr(float(v)) for v in r] for r in _circle(n)[1]]
    rows[k][col] = cell
    return rows


BAD = {
    "empty": ("", ["empty"]),
    "blank lines only": ("\n  \n\n", ["empty"]),
    "header only": ("t,x,y,z\n", ["empty after its header"]),
    "too few rows": (_text(_circle(7)[1]), ["7 rows", "at least 8"]),
    "non-numeric": (_text(_rows_with(4, "abc")), ["line 6", "non-numeric", "'abc'", "column x"]),
    "empty cell": (_text(_rows_with(9, "", col=3)), ["line 11", "non-numeric", "column z"]),
    "NaN": (_text(_rows_with(3, "nan", col=2)), ["line 5", "NaN", "column y"]),
    "infinite": (_text(_rows_with(3, "1e999")), ["line 5", "infinite", "column x"]),
    "wrong number of cells": (_text(_rows_with(5, "1,2")), ["line 7 has 5 cells, expected 4"]),
    "unsorted": (_text([[0.0, 0, 0, 0.7], [0.1, 0, 0, 0.7], [0.05, 0, 0, 0.7]] + _circle(10, 200)[1][3:].tolist()),
                 ["not increasing at line 4", "sort the file by time"]),
    "repeated time": (_text(_circle(20)[1][[0, 1, 2, 2, 3, 4, 5, 6, 7, 8]]), ["not increasing at line 5"]),
    "uneven": (_text([[0.0, 0, 0, 0.7], [0.003, 0, 0, 0.7]] + _circle(10, 200)[1][2:].tolist()),
               ["not at a fixed rate", "line 3", "resample"]),
    "uneven by 1e-5": (_text(np.column_stack([np.arange(20) * 1e-3 + np.r_[0, 1e-8, np.zeros(18)],
                                              np.zeros((20, 2)), np.full(20, 0.7)])), ["not at a fixed rate"]),
    "step of 1e-253 s": (_text(np.column_stack([np.arange(20) * 1e-253, np.zeros((20, 2)), np.full(20, 0.7)])),
                         ["time step 1e-253 s is below 1e-09 s"]),
    "step lost in the time's resolution": (
        _text(np.column_stack([1e9 + np.arange(20) * 1e-6, np.zeros((20, 2)), np.full(20, 0.7)])),
        ["below 0.000119 s", "lose resolution"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_file_gets_one_line_naming_it(tmp_path, case):
    text, words = BAD[case]
    (tmp_path / "bad.csv").write_text(text)
    _refused(tmp_path / "bad.csv", *words)


def test_missing_file_folder_and_bad_lam(tmp_path):
    _refused(tmp_path / "nope.csv", "does not exist")
    _refused(tmp_path, "is not a file")
    path = _write(tmp_path / "c.csv", _circle(20)[1])
    _refused(path, "lam", lam=-1.0)
    with pytest.raises(InvalidType):
        CsvTrajectory(path, lam="big")


def test_values_that_overflow_the_fit_are_refused(tmp_path):
    _, rows = _circle(20)
    rows[:, 1] *= 1e300
    _refused(_write(tmp_path / "o.csv", rows), "spline fit failed", "in m")


def test_limits_are_stated(tmp_path, monkeypatch):
    path = _write(tmp_path / "c.csv", _circle(20)[1])
    monkeypatch.setattr(trajectory_file, "MAX_ROWS", 10)
    _refused(path, "20 rows, more than the 10 accepted")
    monkeypatch.setattr(trajectory_file, "MAX_BYTES", 100)
    _refused(path, "larger than 100 bytes")


def test_evaluation_beyond_the_file_keeps_its_message(tmp_path):
    traj = CsvTrajectory(_write(tmp_path / "c.csv", _circle(501)[1]))
    assert traj.t0 == 0.0 and traj.t1 == 0.5 and traj.describe() == {"type": "csv", "path": str(tmp_path / "c.csv")}
    with pytest.raises(InvalidInput, match=r"covers t = 0 \.\. 0\.5 s; .* up to 2 s \(shorten --duration\)"):
        traj(np.linspace(0, 2, 11))


# --- large files ----------------------------------------------------------------------------


@pytest.mark.slow  # 5-10 s on a shared 2-core machine, half of it writing the file
def test_a_million_rows_are_read_and_fitted(tmp_path, measured):
    """A 78 MB file is read and fitted whole (its time is recorded; speed is bench's to judge)."""
    n = 1_000_000
    t = np.arange(n) / 1000.0
    x = CIRCLE(t)[0]
    path = tmp_path / "big.csv"
    path.write_text("t,x,y,z\n" + "\n".join(map("{!r},{!r},{!r},{!r}".format, t.tolist(), *x.T.tolist())) + "\n")
    start = time.perf_counter()
    traj = CsvTrajectory(path)
    elapsed = time.perf_counter() - start
    measured("CSV of 1,000,000 rows: read and fitted in", elapsed, "s")
    _assert_faithful(traj, t[::997])
