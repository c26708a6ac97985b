"""The C library (``make lib``, ``make install``): layout, consumers by pkg-config and CMake, no heap, float build.

One ``make lib`` (incremental, in build/) and one ``make install`` into a temporary prefix
serve the whole module; every consumer is compiled with ``-std=c99 -pedantic -Wall
-Wextra -Werror`` against the installed tree.
"""

import ctypes
import json
import re
import shlex
import shutil
import subprocess

import numpy as np
import pytest

from deltactl.contract import CONTROLLER_NAMES, gain_names, paper_circle, paper_disturbance
from deltactl.control.controllers import make_controller
from deltactl.simulation.joint_reference import joint_reference
from deltactl.simulation.trajectories import PaperCircle
from tests.c_build import (
    EXAMPLES,
    ROOT,
    CModel,
    compile_c,
    install,
    parse_named_lines,
    pkg_config,
    run,
)

MANIFEST = json.loads((ROOT / "generated" / "manifest.json").read_text())
FUNCTIONS = list(MANIFEST["functions"])
MANIFEST_UNITS = [f for f in MANIFEST["files"] if f.endswith(".c")]
VERSION = re.search(r'^version = "(.+)"', (ROOT / "pyproject.toml").read_text(), re.M).group(1)
SOVERSION = VERSION.split(".")[0]
HEAP = {"malloc", "calloc", "realloc", "free", "reallocarray", "aligned_alloc", "posix_memalign", "memalign",
        "valloc", "pvalloc", "strdup", "strndup", "__libc_malloc"}
#: The only symbols the library takes from outside: libm, and memset.
EXTERNAL = {"acos", "asin", "atan", "atan2", "copysign", "cos", "exp", "fmax", "fmin", "sin", "sincos", "sqrt",
            "sqrtf", "tanh", "memset"}
U = [1.0, -0.5, 0.25]  # the torque of examples/dynamics.c


@pytest.fixture(scope="module")
def prefix(tmp_path_factory):
    return install(tmp_path_factory.mktemp("prefix"))


def _lib(prefix, name="deltactl_model"):
    return prefix / "lib" / f"lib{name}.so.{VERSION}"


# -- the build and the installed tree --------------------------------------------------------


def test_make_lib_uses_the_strict_flags_and_relative_paths():
    proc = run(["make", "--no-print-directory", "-n", "-B", "lib"], cwd=ROOT)
    compiles = [shlex.split(ln) for ln in proc.stdout.splitlines() if " -c generated/deltactl_model_" in ln]
    units = MANIFEST_UNITS
    assert len(units) >= 4 and len(compiles) == 2 * len(units), proc.stdout  # every unit, both precisions
    for argv in compiles:
        for flag in ("-O3", "-fPIC", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"):
            assert flag in argv
    for unit in units:
        mine = [argv for argv in compiles if f"generated/{unit}" in argv]
        assert len(mine) == 2 and sum("-Dcasadi_real=float" in argv for argv in mine) == 1, unit
    assert str(ROOT) not in proc.stdout and "/work" not in proc.stdout and "/home" not in proc.stdout
    assert f"-soname,libdeltactl_model.so.{SOVERSION}" in proc.stdout


def test_installed_tree(prefix):
    for name in ("deltactl_model", "deltactl_model_f32"):
        real = _lib(prefix, name)
        assert real.is_file() and not real.is_symlink()
        assert (prefix / "lib" / f"lib{name}.a").is_file()
        for link in (f"lib{name}.so.{SOVERSION}", f"lib{name}.so"):
            assert (prefix / "lib" / link).is_symlink() and (prefix / "lib" / link).resolve() == real
        dyn = run(["readelf", "-d", real]).stdout
        assert f"Library soname: [lib{name}.so.{SOVERSION}]" in dyn and "[libm.so.6]" in dyn
        for f in (real, prefix / "lib" / f"lib{name}.a"):  # nothing of the build machine's paths inside
            assert str(ROOT).encode() not in f.read_bytes()
    header = (ROOT / "generated" / "deltactl_model.h").read_bytes()
    assert (prefix / "include" / "deltactl_model.h").read_bytes() == header
    cmake = prefix / "lib" / "cmake" / "deltactl_model"
    assert {p.name for p in cmake.iterdir()} == {"deltactl_modelConfig.cmake", "deltactl_modelConfigVersion.cmake"}
    assert str(prefix) not in (cmake / "deltactl_modelConfig.cmake").read_text()  # relocatable
    assert pkg_config(prefix, "--modversion", "deltactl_model") == [VERSION]
    # the rpath: a binary linked by these flags runs with no LD_LIBRARY_PATH (tests/e2e/test_readme_c.py)
    assert pkg_config(prefix, "--libs", "deltactl_model") == [f"-L{prefix}/lib", f"-Wl,-rpath,{prefix}/lib",
                                                              "-ldeltactl_model"]
    assert "-lm" in pkg_config(prefix, "--static", "--libs", "deltactl_model")
    assert "-Dcasadi_real=float" in pkg_config(prefix, "--cflags", "deltactl_model_f32")


def test_exported_symbols_are_the_api(prefix):
    """Only the generated API is exported (CasADi's helpers stay hidden)."""
    suffixes = ("", "_work", "_work_bytes", "_n_in", "_n_out", "_name_in", "_name_out", "_sparsity_in",
                "_sparsity_out", "_default_in", "_checkout", "_release", "_incref", "_decref")
    want = {f + s for f in FUNCTIONS + list(MANIFEST.get("derivatives", {})) for s in suffixes}
    want |= {"deltactl_model_casadi_int_size", "deltactl_model_casadi_real_size", "deltactl_model_casadi_version"}
    for name in ("deltactl_model", "deltactl_model_f32"):
        out = run(["nm", "-D", "--defined-only", _lib(prefix, name)]).stdout
        assert {ln.split()[-1] for ln in out.splitlines()} == want


# -- no heap ---------------------------------------------------------------------------------


def test_no_allocator_among_the_undefined_symbols(prefix):
    """``nm -u``: the objects (every unit, both precisions) and libraries reference libm and memset only."""
    objects = sorted((ROOT / "build" / "obj").glob("*.o")) + sorted((ROOT / "build" / "obj" / "f32").glob("*.o"))
    assert len(objects) == 2 * len(MANIFEST_UNITS), objects
    for path in (*objects, _lib(prefix), _lib(prefix, "deltactl_model_f32")):
        out = run(["nm", "-u", path]).stdout
        undefined = {ln.split()[-1].split("@")[0] for ln in out.splitlines()
                     if ln.split()[0] == "U"}  # weak "w" entries: the C runtime's hooks
        assert not undefined & HEAP, (path, undefined & HEAP)
        assert undefined <= EXTERNAL, (path, undefined - EXTERNAL)


@pytest.fixture(scope="module")
def no_heap(prefix, tmp_path_factory):
    out = tmp_path_factory.mktemp("no_heap")
    exe = compile_c(out / "no_heap", ["no_heap.c"], pkg_config(prefix, "--cflags", "deltactl_model"),
                    [*pkg_config(prefix, "--libs", "deltactl_model"), "-pthread"])
    shim = out / "libcount_alloc.so"
    run(["cc", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "count_alloc.c", "-o", shim], cwd=EXAMPLES)
    return exe, shim


def test_no_heap_call_inside_any_function(no_heap, measured):
    """Every function, in arrays of exactly its stated work sizes, under an LD_PRELOAD heap-call counter."""
    exe, shim = no_heap
    proc = run([exe], env={"LD_PRELOAD": str(shim)})
    lines = proc.stdout.strip().splitlines()
    rows = {ln.split()[0]: [int(v) for v in ln.split()[1:]] for ln in lines[:-2]}
    assert list(rows) == FUNCTIONS  # the program calls every function of the manifest
    assert all(r[4] == 0 for r in rows.values()), {k: r[4] for k, r in rows.items() if r[4]}
    assert lines[-2] == f"total {len(FUNCTIONS)} functions, 0 heap calls inside them"
    assert lines[-1] == "control: 2 heap calls around one malloc and free"  # the counter counts
    measured("heap calls inside the C model's functions (LD_PRELOAD counter)", 0, "calls")
    # Stack per call (painted thread stack): figures, bounded loosely for an embedded target.
    stack = {k: r[5] for k, r in rows.items()}
    assert all(0 <= v < 16384 for v in stack.values()), stack
    assert stack["block_nnsmc"] > stack["fk"] > 0  # the measurement sees the frames
    for name in ("control_ctc", "plant_step", max(stack, key=stack.get)):
        measured(f"stack of one call of {name} (x86-64, gcc -O3)", stack[name], "bytes")
    # The work sizes the library reports are the header's and the manifest's.
    header = (ROOT / "generated" / "deltactl_model.h").read_text()
    for name, (a, r, i, w, _, _) in rows.items():
        assert MANIFEST["functions"][name]["work"] == {"sz_arg": a, "sz_res": r, "sz_iw": i, "sz_w": w}
        assert f" *   {name}: {a}, {r}, {i}, {w}\n" in header


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_exact_work_sizes_suffice_under_valgrind(no_heap):
    proc = subprocess.run(["valgrind", "-q", "--error-exitcode=3", str(no_heap[0]), "--no-stack"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-3000:]


# -- consumers: pkg-config, static, CMake ----------------------------------------------------------


def _python_start_pose(robot):
    ref = joint_reference(robot, PaperCircle(), np.array([0.0]))
    theta, dtheta = robot.ik([0.0, 0.0, 0.7]), ref.dtheta[0]
    return {"theta": theta, "dtheta": dtheta, "x": robot.fk(theta), "M": robot.mass_matrix(theta),
            "g": robot.gravity(theta), "ddtheta": robot.forward_dynamics(theta, dtheta, U)}


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def _check_dynamics(stdout, robot, rtol, measured=None, label=""):
    got, want = parse_named_lines(stdout), _python_start_pose(robot)
    assert set(got) == set(want)
    for k, v in want.items():
        assert got[k].shape == v.shape, k
        err = _rel(got[k], v)
        if measured:
            measured(f"C example dynamics ({label}) vs Python, {k} (relative)", err)
        assert err <= rtol, (k, err)
    return got


def test_pkg_config_consumer(prefix, robot, tmp_path, measured):
    exe = compile_c(tmp_path / "dynamics", ["dynamics.c"], pkg_config(prefix, "--cflags", "deltactl_model"),
                    [*pkg_config(prefix, "--libs", "deltactl_model")])
    shared = _check_dynamics(run([exe]).stdout, robot, 1e-12, measured, "pkg-config")
    # The static library, linked through `pkg-config --static` (which adds -lm), gives the same bits.
    static = compile_c(tmp_path / "dynamics_static", ["dynamics.c"],
                       pkg_config(prefix, "--cflags", "deltactl_model"),
                       ["-static", *pkg_config(prefix, "--static", "--libs", "deltactl_model")])
    assert "libdeltactl_model" not in run(["readelf", "-d", static]).stdout
    again = parse_named_lines(run([static]).stdout)
    assert all(np.array_equal(again[k], shared[k]) for k in shared)


def test_a_consumer_of_the_wrong_precision_is_refused(prefix, tmp_path):
    exe = compile_c(tmp_path / "mixed", ["dynamics.c"], pkg_config(prefix, "--cflags", "deltactl_model"),
                    [*pkg_config(prefix, "--libs", "deltactl_model_f32")])
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "casadi_real" in proc.stderr


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_cmake_consumer(prefix, robot, tmp_path, measured):
    build = tmp_path / "build"
    run(["cmake", "-S", EXAMPLES, "-B", build, f"-DCMAKE_PREFIX_PATH={prefix}", "-DCMAKE_BUILD_TYPE=Release"])
    run(["cmake", "--build", build, "--target", "dynamics", "dynamics_f32"])
    _check_dynamics(run([build / "dynamics"]).stdout, robot, 1e-12, measured, "CMake")
    _check_dynamics(run([build / "dynamics_f32"]).stdout, robot, 5e-6)  # measured 5.1e-7
    cache = (build / "CMakeCache.txt").read_text()
    assert f"deltactl_model_DIR:PATH={prefix}/lib/cmake/deltactl_model" in cache
    flags = (build / "CMakeFiles" / "dynamics_f32.dir" / "flags.make").read_text()
    assert "-Dcasadi_real=float" in flags and "-std=c99" in flags and "-pedantic" in flags


def test_cmake_refuses_a_newer_version(prefix, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "CMakeLists.txt").write_text("cmake_minimum_required(VERSION 3.16)\nproject(t C)\n"
                                        "find_package(deltactl_model 0.2 REQUIRED)\n")
    proc = subprocess.run(["cmake", "-S", str(src), "-B", str(tmp_path / "b"), f"-DCMAKE_PREFIX_PATH={prefix}"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and VERSION in proc.stderr


# -- single precision --------------------------------------------------------------------------

N_CIRCLE, H, LAG = 200, 1e-4, 0.01
#: Worst relative error of the float build against the double build over the circle, about 10x
#: what was measured (the measured values are printed in the run's summary); damping is exact
#: (D = d I with the paper's d = 0), and so is friction (no friction on the paper's robot).
F32_BOUNDS = {
    "fk": 4e-06, "ik": 6e-06, "jacobian": 8e-06, "jacobian_dot": 3e-05, "mass_matrix": 2e-05,
    "coriolis": 4e-05, "coriolis_vector": 4e-05, "gravity": 4e-06, "damping": 0.0, "friction": 0.0,
    "forward_dynamics": 2e-05,
    "inverse_dynamics": 3e-05, "energy": 2e-05, "singularity_measures": 6e-06, "joint_reference": 2e-05,
    "full_coordinates": 2e-06, "full_velocity": 5e-06, "full_mass_matrix": 4e-07, "full_coriolis": 2e-06,
    "full_gravity": 2e-06, "constraint": 2e-06, "constraint_jacobian": 2e-06, "constraint_bias": 3e-06,
    "joint_reference_batch": 2e-05, "control_ctc": 4e-05, "control_smc": 6e-06, "control_nnsmc": 4e-05,
    "step_ctc": 4e-05, "block_ctc": 4e-05, "step_smc": 6e-06, "block_smc": 6e-06, "step_nnsmc": 3e-05,
    "block_nnsmc": 3e-05, "plant_step": 1e-06, "plant_block": 4e-06,
    "regressor": 1.3e-05, "slotine_li_regressor": 1.3e-05, "base_regressor": 1.3e-05, "control_pd": 7e-05,
    "step_pd": 7e-05, "block_pd": 7e-05, "control_actc": 1e-04, "step_actc": 3e-05, "block_actc": 3e-05,
}


def _gains(rows):
    name = next(c for c in CONTROLLER_NAMES if len(gain_names(c)) == rows)
    return make_controller(name).gains_vector()


def circle_inputs(robot):
    """``inputs(i, name, shape)``: the input ``name`` of a function at point i of the paper's circle.

    Points t_i = i / N_CIRCLE s over one revolution.  Joint angles, rates and accelerations are
    the reference there (theta from ik), torques its inverse dynamics, the closed-loop state
    lags the reference by LAG = 10 ms, NN weights a fixed ramp, stage columns at t_i + j h/2.
    """
    t = np.arange(N_CIRCLE) / N_CIRCLE
    offsets = np.concatenate([[-LAG], np.arange(21) * H / 2])
    times = (t[:, None] + offsets[None, :]).ravel()
    ref = joint_reference(robot, PaperCircle(), times).stacked.reshape(9, N_CIRCLE, len(offsets))
    dist = np.array(paper_disturbance(times)).reshape(3, N_CIRCLE, len(offsets))
    circle = [np.array(c) for c in paper_circle(t)]  # x, dx, ddx: (3, N)
    p, p_hat = robot.params.as_vector(), robot.params.scaled(1.3).as_vector()
    W = np.linspace(-0.5, 0.5, 9)

    def get(i, name, shape):
        rows, cols = shape
        now, lag = ref[:, i, 1], ref[:, i, 0]
        fixed = {"p": p, "p_hat": p_hat, "h": [H], "u_limit": [np.inf], "theta": now[0:3], "dtheta": now[3:6],
                 "ddtheta": now[6:9],
                 "state": lag[0:6], "ref_end": ref[:, i, 21], "d_end": dist[:, i, 21]}
        if name in fixed:
            return fixed[name]
        if name in ("x", "dx", "ddx"):
            c = circle[("x", "dx", "ddx").index(name)]
            return c[:, np.arange(i, i + cols) % N_CIRCLE]
        if name == "u":
            return robot.inverse_dynamics(now[0:3], now[3:6], now[6:9])
        if name == "v":  # a reference rate and acceleration (the Slotine-Li regressor)
            return now[3:6]
        if name == "a":
            return now[6:9]
        if name == "q":
            return robot.full_coordinates(now[0:3])
        if name == "dq":
            return robot.full_velocity(now[0:3], now[3:6])
        if name == "X":
            return np.concatenate([lag[0:6], W[:rows - 6]])
        if name in ("ref", "d"):
            return (ref if name == "ref" else dist)[:, i, 1:1 + cols]
        if name == "gains":
            return _gains(rows)
        raise AssertionError(name)

    return get


def f32_errors(d64, f32, inputs, names):
    """Per function, the worst over the circle and its outputs of max|y32 - y64| / max|y64| (each
    output at each point); ``constraint`` (zero on the manifold) and an output that is zero
    (``damping`` of the undamped robot) in absolute terms."""
    worst = {}
    for name in names:
        shapes = d64.signature(name)[0]
        errs = []
        for i in range(N_CIRCLE):
            args = [inputs(i, nm, s) for nm, s in zip(_input_names(d64, name), shapes)]
            for a, b in zip(d64(name, *args), f32(name, *args)):
                if a.size == 0:
                    continue
                scale = 1.0 if name == "constraint" or not np.any(a) else np.max(np.abs(a))
                errs.append(np.max(np.abs(b - a)) / scale)
        worst[name] = max(errs)
    return worst


def _input_names(model, name):
    f = model._symbol(f"{name}_name_in", ctypes.c_char_p, ctypes.c_longlong)
    return [f(i).decode() for i in range(len(model.signature(name)[0]))]


def test_single_precision_build_against_double(prefix, robot, measured):
    d64 = CModel(_lib(prefix))
    f32 = CModel(_lib(prefix, "deltactl_model_f32"), ctypes.c_float)
    errs = f32_errors(d64, f32, circle_inputs(robot), FUNCTIONS)
    for name, e in errs.items():
        measured(f"float build vs double, {name}" + (" (absolute, m)" if name == "constraint" else ""), e)
    bad = {n: e for n, e in errs.items() if not e <= F32_BOUNDS[n]}
    assert not bad, bad
    assert all(e > 1e-8 for n, e in errs.items() if n not in ("damping", "friction"))  # float is not double
