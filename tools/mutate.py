"""Mutation checks: deliberate bugs the tests must catch (``make mutate``).

Each mutation is one text substitution in one file of a scratch copy of the repository
(the tracked and untracked-but-not-ignored files of the working tree, copied into a
temporary folder; the real tree is never edited).  The pattern must occur exactly once,
so a refactor that moves the code makes this script fail loudly instead of passing
silently.  A mutation under ``derive/`` or of ``deltactl/contract.py`` (the manifest's source
hash covers both) regenerates the scratch copy's ``generated/`` (``PYTHONHASHSEED=0 python -m
derive generated``) before its tests run, so the compiled model carries the bug and the tests,
not a library refusing to load, must catch it.
The tests run with the real tree's virtual environment, with
``PYTHONPATH`` pointing at the scratch copy and ``DELTACTL_CACHE_DIR`` in a temporary
folder seeded with the real tree's compiled units (so only the units a mutation changes
are compiled), each mutation under a time limit.

A mutation is *caught* when at least one of its tests fails (or errors); the table names
them.  The unmutated copy runs every listed test first: they must pass there, or a
"catch" would mean nothing.  Exit code 0 only if every mutation was caught.

Usage: ``python tools/mutate.py [--only a,c] [--keep]`` (``--keep`` leaves the scratch folders).
"""

import argparse
import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = ROOT / ".venv" / "bin" / "python"
#: Wall-clock limit of one mutation's tests (s); pytest-timeout bounds each test at 120 s as well.
TIME_LIMIT = 600

LAWS = "tests/validation/test_laws.py"
LOOPS = "tests/validation/test_loops.py"
IDENT = "tests/unit/test_identification_estimate.py"
PLAN_JOINTS = "tests/validation/test_plan_joints.py::"
PLAN_LIMITS = PLAN_JOINTS + "test_every_joints_speed_and_jerk_limit_the_time_scaling"
PLAN_JOINTS += "test_every_joints_torque_limits_the_time_scaling"
REPORT_TABLES = "tests/e2e/test_report_tables.py"
METRICS = "tests/unit/test_metrics_by_hand.py"
SAT = f"{LOOPS}::test_the_disturbance_acts_beyond_the_drive_limit"
LOCKSTEP = "tests/validation/test_lockstep.py"


@dataclasses.dataclass(frozen=True)
class Mutation:
    key: str
    name: str
    file: str  # relative to the repository
    old: str
    new: str
    tests: tuple  # pytest node ids or files, relative to the repository

    @property
    def derive(self):
        """The generated model depends on the file: regenerate it (the manifest hashes both)."""
        return self.file.startswith("derive/") or self.file == "deltactl/contract.py"


MUTATIONS = (
    Mutation("a", "gravity's sign flipped (the legs' potential)", "derive/lagrangian.py",
             "self.V = -g * (m1 * L1 / 2", "self.V = g * (m1 * L1 / 2",
             ("tests/model/test_dynamics.py", "tests/validation/test_mujoco.py::test_projected_mass_matrix_and_gravity",
              "tests/validation/test_energy.py", "tests/validation/test_multiplier_form.py")),
    Mutation("b", "NN-SMC learning rule sign flipped (dW = +eta s sigma^T)", "derive/closed_loop.py",
             'dW = -G["eta"] * ca.mtimes(s, sigma.T)', 'dW = G["eta"] * ca.mtimes(s, sigma.T)', (LAWS,)),
    Mutation("c", "SMC's Lambda and Kpd swapped in the runtime's gain vector", "deltactl/control/controllers.py",
             'return {"Lambda": self.Lambda, "Kpd": self.Kpd, "Ks": self.Ks, "arctan_c": c}',
             'return {"Lambda": self.Kpd, "Kpd": self.Lambda, "Ks": self.Ks, "arctan_c": c}', (LAWS,)),
    Mutation("d", "SMC switching term's sign flipped (u_eq + Ks sw(s))", "derive/closed_loop.py",
             'return u_eq - G["Ks"] * sw, ca.SX(0, 1)', 'return u_eq + G["Ks"] * sw, ca.SX(0, 1)', (LAWS,)),
    Mutation("e", "CTC's Kp and Kd swapped in the law", "derive/closed_loop.py",
             'a = ddth_d - G["Kd"] * de - G["Kp"] * e', 'a = ddth_d - G["Kp"] * de - G["Kd"] * e', (LAWS,)),
    Mutation("f", "RBF width not squared in sigma", "derive/closed_loop.py",
             'reciprocal(G["rbf_width"] ** 2))', 'reciprocal(G["rbf_width"]))', (LAWS,)),
    Mutation("g", "the closed-loop plant ignores the disturbance d", "derive/closed_loop.py",
             'robot.forward_dynamics(saturate(u, limit) + d[:, k])', 'robot.forward_dynamics(saturate(u, limit))',
             (LAWS, LOOPS)),
    Mutation("h", "a wrong reflected inertia (N J_m for N^2 J_m on the shoulders)", "derive/redundant.py",
             'M[k, k] = M[k, k] + P["gear_ratio"] ** 2 * P["rotor_inertia"]',
             'M[k, k] = M[k, k] + P["gear_ratio"] * P["rotor_inertia"]',
             ("tests/validation/test_drivetrain.py",)),
    Mutation("i", "the sliding laws' friction at dtheta instead of dtheta_r", "derive/closed_loop.py",
             "m.friction_at(dth_r)", "m.friction_at(m.dtheta)", (LAWS,)),
    Mutation("j", "NN-SMC reads its weights row-major (W transposed)", "derive/closed_loop.py",
             "W = ca.reshape(z, 3, 3)", "W = ca.reshape(z, 3, 3).T", (LAWS,)),
    Mutation("k", "the sampled-mode plant ignores the torque limit", "derive/closed_loop.py",
             "applied = saturate(u, limit)", "applied = u", ("tests/unit/test_sensing.py",)),
    Mutation("l", "the encoder's joint resolution without the gear ratio (2 pi / counts)",
             "deltactl/control/sensing.py",
             'return 2 * math.pi / (self.encoder_counts * float(getattr(params, "gear_ratio", 1.0'
             ')))',
             "return 2 * math.pi / self.encoder_counts",
             ("tests/unit/test_sensing.py::test_a_geared_encoder_counts_motor_turns",)),
    Mutation("m", "the disturbance inside the saturation, sat(u + d) (continuous mode)",
             "derive/closed_loop.py", "robot.forward_dynamics(saturate(u, limit) + d[:, k])",
             "robot.forward_dynamics(saturate(u + d[:, k], limit))", (SAT,)),
    Mutation("n", "the disturbance inside the saturation, sat(u + d) (sampled mode)",
             "derive/closed_loop.py", "m.forward_dynamics(applied + d[:, k])",
             "m.forward_dynamics(saturate(u + d[:, k], limit))", (SAT,)),
    Mutation("o", "weighted least squares with the weights dropped",
             "deltactl/identification/estimate.py", "Wj, zj = Y / sigma[None, :, None], u / sigma",
             "Wj, zj = Y + 0 * sigma[None, :, None], u + 0 * sigma", (IDENT,)),
    Mutation("p", "the identification's excitation check on the unweighted regressor",
             "deltactl/identification/estimate.py",
             "W = (Y / sigma[None, :, None]).reshape(-1, Y.shape[2])",
             "W = Y.reshape(-1, Y.shape[2])", (IDENT,)),
    Mutation("q", "the log's torques low-pass filtered twice (the regressor once)",
             "deltactl/identification/logs.py", "    u = _filtered(sos, u)\n",
             "    u = _filtered(sos, _filtered(sos, u))\n",
             (IDENT,)),
    Mutation("r", "the time scaling's torque check on joints 1-2 only",
             "deltactl/planning/timescale.py",
             '"torque": np.max(np.abs(u)) / limits.torque',
             '"torque": np.max(np.abs(u[:, :2])) / limits.torque', (PLAN_JOINTS,)),
    Mutation("ac", "the time scaling's speed check on joints 1-2 only",
             "deltactl/planning/timescale.py",
             '"speed": np.max(np.abs(dth)) / limits.speed',
             '"speed": np.max(np.abs(dth[:, :2])) / limits.speed', (PLAN_LIMITS,)),
    Mutation("ad", "the time scaling's jerk check on joints 1-2 only",
             "deltactl/planning/timescale.py",
             '"jerk": np.max(np.abs(jerk)) / limits.jerk',
             '"jerk": np.max(np.abs(jerk[:, :2])) / limits.jerk', (PLAN_LIMITS,)),
    Mutation("s", "the plan's recorded peak torque of joint 3 is joint 2's",
             "deltactl/planning/verify.py",
             '"torque_Nm": np.max(np.abs(u), axis=0)',
             '"torque_Nm": np.max(np.abs(u[:, [0, 1, 1]]), axis=0)', (PLAN_JOINTS,)),
    Mutation("t", "the animation's torque bars drawn for joints 2, 1, 3",
             "deltactl/visual/animation.py",
             "for bar, v in zip(self.bars, self.run.u[k]):",
             "for bar, v in zip(self.bars, self.run.u[k][[1, 0, 2]]):",
             ("tests/unit/test_animation.py::test_each_torque_bar_shows_its_joints_torque",)),
    Mutation("u", "the report's metric columns shifted by one", "deltactl/visual/report.py",
             'rows = [[lab, *[r.get(k) for k in METRIC_KEYS], r.get("complete")]',
             'rows = [[lab, r.get("complete"), *[r.get(k) for k in METRIC_KEYS]]',
             (REPORT_TABLES,)),
    Mutation("v", "the report's per-run options under the wrong run's column",
             "deltactl/visual/report.py",
             "(k, *[f.get(k) for f in flat.values()])",
             "(k, *[f.get(k) for f in list(flat.values())[::-1]])", (REPORT_TABLES,)),
    Mutation("w", "the contract's reflected inertia N J_m for N^2 J_m (the regressor's pi)",
             "deltactl/contract.py",
             "params.gear_ratio ** 2 * params.rotor_inertia, params.damping",
             "params.gear_ratio * params.rotor_inertia, params.damping",
             ("tests/validation/test_identification.py",)),
    Mutation("x", "the run's max_abs_torque_Nm over joints 1-2 only",
             "deltactl/simulation/metrics.py",
             "self._u_max = max(self._u_max, float(np.max(np.abs(u))))",
             "self._u_max = max(self._u_max, float(np.max(np.abs(u[:, :2]))))", (METRICS,)),
    Mutation("y", "the run's max_joint_error_rad over joints 1-2 only",
             "deltactl/simulation/metrics.py",
             "self._e_max = max(self._e_max, float(np.max(np.abs(e))))",
             "self._e_max = max(self._e_max, float(np.max(np.abs(e[:, :2]))))", (METRICS,)),
    Mutation("z", "the saturated fraction counting joint 1's torque only",
             "deltactl/simulation/metrics.py",
             "np.any(np.abs(u_cmd) > self.limit, axis=1)", "np.abs(u_cmd[:, 0]) > self.limit",
             (METRICS,)),
    Mutation("aa", "the exported MJCF's armature N J_m for N^2 J_m", "deltactl/model/mjcf.py",
             'armature="{_f(p.gear_ratio ** 2 * p.rotor_inertia)}"',
             'armature="{_f(p.gear_ratio * p.rotor_inertia)}"',
             ("tests/validation/test_export_mjcf.py::"
              "test_exported_model_agrees_with_the_compiled_model",)),
    Mutation("ab", "identified.md's value and std columns swapped",
             "deltactl/identification/output.py",
             'lines.append(f"| {name} | {text} | {v:.6g} | {s:.3g} | {rel} | {unit} |")',
             'lines.append(f"| {name} | {text} | {s:.3g} | {v:.6g} | {rel} | {unit} |")',
             ("tests/unit/test_identification_cli.py::"
              "test_identified_md_tables_are_identified_json_under_their_headings",)),
    Mutation("ae", "every lockstep lane's paper disturbance scaled as lane 0's", "deltactl/simulation/batch.py",
             "np.multiply(chunk.disturbance_stack, g.scale, out=d[:, :, lane])",
             "np.multiply(chunk.disturbance_stack, group[0].scale, out=d[:, :, lane])", (LOCKSTEP,)),
    Mutation("af", "a lockstep lane's metrics without each chunk's last sample", "deltactl/simulation/batch.py",
             "keep = m if bad is None else bad", "keep = m - 1 if bad is None else bad", (LOCKSTEP,)),
    Mutation("ag", "the continuous lockstep loop never freezes a lane whose state turned non-finite",
             "derive/lockstep_c.py", "if (!ok && diverged[l] < 0) diverged[l] = j;\n    }}\n    for (int i = 0; i < {nx}",
             "(void)ok;\n    }}\n    for (int i = 0; i < {nx}", (LOCKSTEP,)),
    Mutation("ah", "the sampled lockstep loop never freezes a lane whose state turned non-finite",
             "derive/lockstep_c.py", "if (!ok && diverged[l] < 0) diverged[l] = j;\n    }}\n    if (j % k_out",
             "(void)ok;\n    }}\n    if (j % k_out", (LOCKSTEP,)),
)


def source_files():
    """Tracked and untracked-but-not-ignored files of the working tree (relative paths)."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                         check=True, capture_output=True).stdout
    return [p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def scratch_copy(dest):
    for rel in source_files():
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def apply(copy, m):
    path = copy / m.file
    text = path.read_text()
    n = text.count(m.old)
    if n != 1:
        raise SystemExit(f"mutation {m.key} ({m.name}): the pattern {m.old!r} occurs {n} times in {m.file}, "
                         "expected exactly once; update tools/mutate.py to the code as it is now")
    path.write_text(text.replace(m.old, m.new))


def environment(copy, cache):
    env = {k: v for k, v in os.environ.items() if not k.startswith("DELTACTL_")}
    env.update(PYTHONPATH=str(copy), DELTACTL_CACHE_DIR=str(cache), PYTHONHASHSEED="0", PYTHONDONTWRITEBYTECODE="1")
    return env


def seed_cache(cache):
    """Put the real tree's verified builds in ``cache``: every unit's object and the libraries.

    The cache is keyed by each unit's hash, so a mutation outside derive/ compiles nothing
    and one under derive/ compiles only the units its regenerated C changes (then links).
    """
    code = "from deltactl.model.library import load_library; print(load_library().path)"
    proc = subprocess.run([str(PYTHON), "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "DELTACTL_GENERATED_DIR"})
    if proc.returncode != 0:
        raise SystemExit(f"cannot load the real tree's model: {proc.stderr.strip()}")
    lib = Path(proc.stdout.strip().splitlines()[-1])
    cache.mkdir(parents=True, exist_ok=True)
    for f in lib.parent.iterdir():
        if f.suffix in (".o", ".so", ".sha256"):
            shutil.copy2(f, cache / f.name)


def check_imports(copy, env):
    code = "import deltactl, derive; print(deltactl.__file__); print(derive.__file__)"
    out = subprocess.run([str(PYTHON), "-c", code], cwd=copy, env=env, capture_output=True, text=True, check=True)
    for line in out.stdout.split():
        if not Path(line).resolve().is_relative_to(copy.resolve()):
            raise SystemExit(f"the scratch copy imports {line}, not its own code")


def derive(copy, env):
    proc = subprocess.run([str(PYTHON), "-m", "derive", "generated"], cwd=copy, env=env, capture_output=True,
                          text=True, timeout=TIME_LIMIT)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return "derive failed: " + " / ".join(tail)
    return ""


def run_tests(copy, env, tests, report):
    cmd = [str(PYTHON), "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}", *tests]
    try:
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=TIME_LIMIT)
    except subprocess.TimeoutExpired:
        return None, [f"time limit {TIME_LIMIT} s"]
    failed = []
    if report.is_file():
        for case in ET.parse(report).getroot().iter("testcase"):
            bad = case.find("failure") if case.find("failure") is not None else case.find("error")
            if bad is not None:
                name = f"{case.get('classname', '').split('.')[-1]}::{case.get('name')}"
                failed.append(name)
    if proc.returncode not in (0, 1):
        failed.append(f"pytest exit code {proc.returncode}: " + " / ".join(proc.stdout.strip().splitlines()[-2:]))
    return proc.returncode, failed


def one(m, work, keep):
    copy = work / f"copy-{m.key}"
    cache = work / f"cache-{m.key}"
    t0 = time.perf_counter()
    scratch_copy(copy)
    env = environment(copy, cache)
    if m.key != "baseline":
        apply(copy, m)
    check_imports(copy, env)
    note = ""
    seed_cache(cache)
    if m.derive:
        note = derive(copy, env)
    if note:  # the derive stage's own checks refused the mutated model
        status, failed = "caught", [note]
    else:
        code, failed = run_tests(copy, env, m.tests, work / f"report-{m.key}.xml")
        status = "NOT CAUGHT (time limit)" if code is None else "caught" if code != 0 else "NOT CAUGHT"
    if not keep:
        shutil.rmtree(copy, ignore_errors=True)
        shutil.rmtree(cache, ignore_errors=True)
    return (status, failed), time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--only", help="comma-separated mutation keys (default: all)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copies (printed)")
    args = ap.parse_args(argv)
    if not PYTHON.is_file():
        raise SystemExit(f"no {PYTHON}: run `make test` once to create the virtual environment")
    chosen = [m for m in MUTATIONS if not args.only or m.key in args.only.split(",")]
    work = Path(tempfile.mkdtemp(prefix="deltactl-mutate-"))
    rows, ok = [], True
    try:
        tests = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
        base = Mutation("baseline", "no mutation (every listed test must pass)", "-", "", "", tests)
        (status, failed), dt = one(base, work, args.keep)
        if status != "NOT CAUGHT":  # i.e. something failed without a mutation
            raise SystemExit("the unmutated copy fails its tests: " + "; ".join(failed))
        rows.append(("-", base.name, "-", f"{len(tests)} files/tests", "pass", dt))
        for m in chosen:
            (status, failed), dt = one(m, work, args.keep)
            ok &= status == "caught"
            shown = ", ".join(failed[:3]) + (f" (+{len(failed) - 3} more)" if len(failed) > 3 else "")
            rows.append((m.key, m.name, m.file, ", ".join(Path(t).name for t in m.tests), f"{status}: {shown}", dt))
            print(f"[{m.key}] {status} in {dt:.0f} s", file=sys.stderr, flush=True)
    finally:
        if args.keep:
            print(f"scratch copies kept in {work}", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)
    print("| mutation | where | tests run | caught (which test failed) | time |")
    print("|---|---|---|---|---:|")
    for key, name, where, tests, status, dt in rows:
        print(f"| ({key}) {name} | `{where}` | {tests} | {status} | {dt:.0f} s |")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
