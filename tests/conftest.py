"""Shared fixtures: the compiled model loaded once per session, a seeded generator."""

import numpy as np
import pytest

from deltactl import Delta, Params


@pytest.fixture(scope="session")
def params():
    return Params.paper()


@pytest.fixture(scope="session")
def robot(params):
    """The paper's robot, compiled model loaded once."""
    return Delta(params)


@pytest.fixture(scope="session", autouse=True)
def session_cache(tmp_path_factory):
    """A cache for the session holding the compiled units (``make test`` builds them in build/model).

    Tests that load a copy of generated/ (no build/model beside it) or run the CLI in a
    subprocess find every unit there, so none compiles the model inside its time limit.
    """
    import os

    from tests import seed_cache

    # its own robot: a test module may define fixtures named ``robot`` or ``params`` of a narrower
    # scope, or parametrize over ``params``
    cache = seed_cache(tmp_path_factory.mktemp("cache"), Delta(Params.paper()).library)
    old = os.environ.get("DELTACTL_CACHE_DIR")
    os.environ["DELTACTL_CACHE_DIR"] = str(cache)
    yield cache
    if old is None:
        os.environ.pop("DELTACTL_CACHE_DIR", None)
    else:
        os.environ["DELTACTL_CACHE_DIR"] = old


@pytest.fixture
def fake_compiler(robot):
    """``fake_compiler(folder) -> (cc, log)``: a ``CC`` that "builds" by copying the session's library.

    It copies the library the session loaded to its ``-o`` argument and appends a line to
    ``log`` per call, so the loader's rebuild logic (digest check, temporary name, rename,
    digest file) runs in full without a 10-20 s compile.  Real rebuilds with the system
    compiler are tested in ``tests/unit/test_library_errors.py``.
    """

    def make(folder):
        log, cc = folder / "cc.log", folder / "fake-cc"
        cc.write_text("#!/bin/sh\nout=\nwhile [ $# -gt 0 ]; do [ \"$1\" = -o ] && out=\"$2\"; shift; done\n"
                      f"cp '{robot.library.path}' \"$out\" && echo built >> '{log}'\n")
        cc.chmod(0o755)
        return cc, log

    return make


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


_MEASURED = {}
_PENDING = []  # this process's figures since its last report (pytest-xdist sends them to the controller)
_PROPERTY = "deltactl_measured"


def _keep(label, value, unit):
    old = _MEASURED.get(label, (-np.inf, unit))[0]
    _MEASURED[label] = (max(old, float(value)), unit)


def record(label, value, unit=""):
    """Keep the worst (largest) value per label for the end-of-run report (the README quotes these)."""
    _keep(label, value, unit)
    _PENDING.append((label, float(value), unit))


def within_bound(label, value, bound, unit=""):
    """:func:`record` ``value`` and assert ``value < bound``.

    Bounds sit within about 10x of the value measured (noted beside each), so a real change shows.
    """
    record(label, value, unit)
    assert value < bound, f"{label}: {value:.3g} {unit}, bound {bound:.3g}"


@pytest.fixture
def measured():
    """``measured(label, value, unit)``: :func:`record` as a fixture."""
    return record


@pytest.fixture
def within():
    """``within(label, value, bound, unit)``: :func:`within_bound` as a fixture."""
    return within_bound


#: The files that take longest (10-27 s of CPU each, docs/validation.md), run first: `make test`'s
#: two processes take whole files in collection order, so a long file started last would keep
#: one process busy while the other waits.
LONGEST_FIRST = ("validation/test_planning.py", "unit/test_memory.py", "e2e/test_one_writer_processes.py",
                 "unit/test_plan_tracking.py", "model/test_derive_checks.py", "model/test_derivatives.py",
                 "unit/test_progress.py", "unit/test_cli_plan.py", "validation/test_lockstep.py",
                 "validation/test_loops.py", "e2e/test_c_library.py", "model/test_generated.py",
                 "validation/test_plan_joints.py", "validation/test_tracking.py")


def pytest_collection_modifyitems(config, items):
    """Put :data:`LONGEST_FIRST`'s files first (a stable sort: every other order is kept)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0].removeprefix("tests/"), len(rank)))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Attach the figures a test recorded to its report, which xdist carries to the controller."""
    outcome = yield
    report = outcome.get_result()
    if _PENDING:
        report.user_properties.extend((_PROPERTY, m) for m in _PENDING)
        _PENDING.clear()


def pytest_runtest_logreport(report):
    """Gather the figures of reports from every process (keeping the worst value is idempotent)."""
    for name, m in report.user_properties:
        if name == _PROPERTY:
            _keep(*m)


def pytest_terminal_summary(terminalreporter):
    """Print the figures the validation tests measured (the README quotes these)."""
    if _MEASURED:
        terminalreporter.section("measured figures (worst case per label)")
        for label in sorted(_MEASURED):
            value, unit = _MEASURED[label]
            terminalreporter.write_line(f"{label:64s} {value:9.2e} {unit}")


def random_reachable(robot, rng, n, box=((-0.45, 0.45), (-0.45, 0.45), (0.5, 0.9)), max_cond=200.0):
    """``n`` reachable, well-conditioned joint configurations (N, 3), drawn via IK of a box."""
    out = []
    while sum(len(o) for o in out) < n:
        x = np.column_stack([rng.uniform(*b, 4 * n) for b in box])
        th = robot.library["ik"].map(len(x))(x.T, robot.params.as_vector())
        th = np.asarray(th).T
        ok = np.all(np.isfinite(th), axis=1)
        th = th[ok]
        cond = np.linalg.cond(robot.jacobian(th))
        out.append(th[cond < max_cond])
    return np.concatenate(out)[:n]


@pytest.fixture(scope="session")
def reachable():
    """The ``random_reachable(robot, rng, n)`` helper, for tests that need configurations."""
    return random_reachable
