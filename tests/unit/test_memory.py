"""Memory grows with the work, never with an option: each bound measured on a scaled-down case.

The peak RSS checks run a snippet in a fresh interpreter after a small warm-up run (which
loads the compiled model) and compare the peak resident set after the case with the one
before it (``ru_maxrss``); ``make memory`` (bench/memory.py) runs the full-size cases.
"""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import deltactl.simulation.horizon as horizon_module
from deltactl import simulate
from deltactl.cli import main
from deltactl.control.sensing import Sensing
from deltactl.errors import InvalidInput
from deltactl.simulation.horizon import Horizon

WARM_UP = """
import resource
from deltactl import simulate
def peak():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
simulate("ctc", duration=0.2, output_rate=5.0)
base = peak()
"""


def peak_growth(code):
    """Peak RSS growth (MB) of ``code`` run after :data:`WARM_UP` in a new interpreter."""
    snippet = WARM_UP + textwrap.dedent(code) + "\nprint(peak() - base)\n"
    out = subprocess.run(
        [sys.executable, "-c", snippet], capture_output=True, text=True, check=True
    )
    return float(out.stdout.split()[-1])


# -- simulate: the output rate, the step, the control rate and the delay ----------


def test_a_long_output_period_is_split_into_bounded_chunks(robot, monkeypatch):
    monkeypatch.setattr(horizon_module, "CHUNK_STEPS", 70)
    monkeypatch.setattr(horizon_module, "CACHE_STAGES", 1)
    for mode in ("continuous", "sampled"):
        h = Horizon(robot, duration=0.2, mode=mode, output_rate=10.0)  # 1000 steps per sample
        chunks = list(h.chunks())
        assert max(c.samples * c.k for c in chunks) <= 70
        assert sum(c.samples * c.k for c in chunks) == h.n
        assert [c.first for c in chunks if c.outputs] == list(range(h.n_out))


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_a_split_output_sample_gives_the_same_numbers(robot, mode, monkeypatch):
    """Pieces of 20-step rows, 60 steps each, and a remainder: the same arithmetic, same order."""
    sensing = Sensing(noise=1e-4, delay=2, encoder_counts=2**16) if mode == "sampled" else None
    kw = dict(
        robot=robot, duration=0.2, mode=mode, output_rate=50.0, controller="nnsmc", sensing=sensing
    )
    whole = simulate(**kw)
    monkeypatch.setattr(horizon_module, "CHUNK_STEPS", 70)
    monkeypatch.setattr(horizon_module, "ROW_STEPS", 20)
    assert Horizon(robot, duration=0.2, mode=mode, output_rate=50.0).piece == (3, 20)
    parts = simulate(**kw)
    for name in ("t", "theta", "dtheta", "theta_d", "x", "x_d", "u", "u_cmd"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name), err_msg=name)


def test_a_python_engine_run_in_pieces_gives_the_same_numbers(robot, monkeypatch):
    kw = dict(
        robot=robot,
        duration=0.04,
        mode="sampled",
        output_rate=50.0,
        controller="ctc",
        engine="python",
    )
    whole = simulate(**kw)
    monkeypatch.setattr(horizon_module, "CHUNK_STEPS", 70)
    monkeypatch.setattr(horizon_module, "ROW_STEPS", 20)
    parts = simulate(**kw)
    np.testing.assert_array_equal(parts.theta, whole.theta)
    np.testing.assert_array_equal(parts.u, whole.u)


def test_a_long_output_period_runs_in_bounded_memory():
    # 40,000 RK4 steps per output sample: 320 MB more in one chunk, 16 MB in pieces
    growth = peak_growth('simulate("ctc", duration=4.0, output_rate=0.25)')
    print(f"simulate, 4 s at 0.25 Hz output: peak RSS +{growth:.0f} MB")
    assert growth < 60


def test_a_long_delay_queue_is_not_kept_for_every_period():
    # 1,000 periods of delay at 10 kHz: 960 MB more with the queue kept per period, 126 MB without
    growth = peak_growth("""
        from deltactl.control.sensing import Sensing
        from deltactl.errors import SimulationDiverged
        try:
            simulate("ctc", duration=2.0, mode="sampled", control_rate=1e4,
                     sensing=Sensing(delay=1000))
        except SimulationDiverged:
            pass
    """)
    print(f"simulate, delay 1000 periods at 10 kHz: peak RSS +{growth:.0f} MB")
    assert growth < 300


def test_a_control_period_longer_than_a_chunk_is_refused(robot, capsys, tmp_path):
    with pytest.raises(InvalidInput, match="control period.*RK4 steps"):
        Horizon(robot, duration=10.0, mode="sampled", control_rate=0.2, output_rate=0.2)
    code = main(
        [
            "simulate",
            "--controller",
            "ctc",
            "--duration",
            "10",
            "--mode",
            "sampled",
            "--control-rate",
            "0.2",
            "--output-rate",
            "0.2",
            "--out",
            str(tmp_path / "X"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "raise control_rate or take a larger h" in err[0], err
    assert not (tmp_path / "X").exists()


def test_output_samples_off_the_control_grid_that_meet_too_rarely_are_refused(robot, monkeypatch):
    monkeypatch.setattr(horizon_module, "CHUNK_STEPS", 70)
    monkeypatch.setattr(horizon_module, "UNALIGNED_STEPS", 140)
    # 7 and 30 steps meet every 210 steps, more than 140: refused; 7 and 20 every 140: run whole
    with pytest.raises(InvalidInput, match="meet only every 210 steps"):
        Horizon(robot, duration=0.21, mode="sampled", control_rate=1 / 3e-3, output_rate=1 / 7e-4)
    h = Horizon(robot, duration=0.14, mode="sampled", control_rate=1 / 2e-3, output_rate=1 / 7e-4)
    assert h.piece is None and max(c.samples * c.k for c in h.chunks()) == 140


# -- batches of the model's functions: maps of bounded sizes, a bounded cache ----------


def test_batches_of_any_length_use_a_bounded_set_of_maps(robot):
    from deltactl.model.blocks import MAP_BLOCK, segments

    th = np.tile([[0.1, 0.2, 0.3]], (3000, 1))
    for n in range(1, 3000, 37):
        robot.mass_matrix(th[:n])
    sizes = {k[2] for k in robot.library._cache._items if k[:2] == ("buffered", "mass_matrix")}
    assert sizes <= {MAP_BLOCK >> i for i in range(11)}
    assert [hi - lo for lo, hi in segments(3 * MAP_BLOCK + 5)] == [MAP_BLOCK] * 3 + [4, 1]


def test_a_batch_in_blocks_equals_the_samples_one_by_one(robot, rng):
    th = rng.uniform(-0.3, 0.6, (1024 + 512 + 7, 3))
    M = robot.mass_matrix(th)
    one = np.array([robot.mass_matrix(t) for t in th[[0, 1023, 1024, 1535, 1536, -1]]])
    np.testing.assert_array_equal(M[[0, 1023, 1024, 1535, 1536, -1]], one)
    A, B = robot.linearize(th[:1030], 0 * th[:1030], 0 * th[:1030])
    np.testing.assert_array_equal(A[1029], robot.linearize(th[1029], 0 * th[0], 0 * th[0])[0])


def test_the_library_cache_keeps_the_most_recent():
    from deltactl.model.blocks import LRUCache

    cache = LRUCache(3)
    for k in "abcd":
        cache.get(k, lambda k=k: k.upper())
    cache.get("b", lambda: "rebuilt")
    cache.get("e", lambda: "E")
    assert len(cache) == 3 and list(cache._items) == ["d", "b", "e"]


def test_many_batch_lengths_run_in_bounded_memory():
    # 40 batches of 20,000 to 21,500 rows: 258 MB more with a map per length, 0 with bounded maps
    growth = peak_growth("""
        import numpy as np
        from deltactl import Delta
        robot, th = Delta(), np.tile([[0.1, 0.2, 0.3]], (22000, 1))
        for k in range(40):
            robot.mass_matrix(th[:20000 + 37 * k])
    """)
    print(f"mass_matrix, 40 batch lengths of ~20k rows: peak RSS +{growth:.0f} MB")
    assert growth < 60


# -- animate and report: frames stream to the encoder ----------


def test_a_streamed_gif_decodes_to_every_drawn_frame(tmp_path):
    from PIL import Image

    from deltactl.visual import animation as anim
    from tests.unit.test_animation import write_circle_run

    run = write_circle_run(tmp_path / "run", duration=1.0, rate=100.0)
    info = anim.animate(run, out=tmp_path / "a.gif", fps=5)
    renderer = anim.Renderer(anim.find_runs(run))
    times = anim.frame_times(renderer.duration, 5, 1.0)
    rgb = [Image.fromarray(renderer.draw(t)).convert("RGB") for t in times]
    probe = np.concatenate([np.asarray(rgb[i]) for i in (0, 3, 5)])
    palette = Image.fromarray(probe).quantize(
        255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    with Image.open(info.path) as im:
        assert im.n_frames == info.frames == len(times) == 6
        for k, want in enumerate(rgb):
            im.seek(k)
            expected = np.asarray(
                want.quantize(palette=palette, dither=Image.Dither.NONE).convert("RGB")
            )
            np.testing.assert_array_equal(
                np.asarray(im.convert("RGB")), expected, err_msg=f"frame {k}"
            )


def test_animating_a_long_run_streams_its_frames(tmp_path):
    # 91 frames of 640 x 560 (1.4 MB each): 130 MB more when they are kept, a few MB when streamed
    from tests.unit.test_animation import write_circle_run

    run = write_circle_run(tmp_path / "run", duration=3.0, rate=1000.0)
    growth = peak_growth(f"""
        from deltactl.visual.animation import animate
        animate({str(run)!r}, out={str(tmp_path / "f.png")!r}, frame=0.0)
        base = peak()
        animate({str(run)!r}, out={str(tmp_path / "a.gif")!r}, fps=30)
        animate({str(run)!r}, out={str(tmp_path / "a.mp4")!r}, fps=30)
    """)
    print(f"animate, 91 frames to GIF and MP4: peak RSS +{growth:.0f} MB")
    assert growth < 60


@pytest.mark.parametrize(
    "args, words",
    [
        (["--fps", "50", "--speed", "1e-9"], "raise --speed or lower --fps"),
        (["--fps", "1e300", "--speed", "1e-300", "--out", "a.mp4"], "frames"),
    ],
)
def test_frame_counts_no_one_can_watch_are_refused(tmp_path, capsys, args, words):
    from tests.unit.test_animation import write_circle_run

    run = write_circle_run(tmp_path / "run", duration=1.0, rate=100.0)
    args = [str(tmp_path / a) if a.endswith(".mp4") else a for a in args]
    assert main(["animate", str(run), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


# -- identify: the regressor filtered in place, assembled without a second copy ----------


def test_identifying_a_long_log_keeps_one_copy_of_its_regressor():
    # 200,000 rows: 124 MB more with the regressor filtered and assembled by copies, 59 MB in place
    growth = peak_growth("""
        from pathlib import Path
        import numpy as np
        from deltactl import Delta
        from deltactl.identification import identify
        from deltactl.identification.logs import Log
        from deltactl.planning.motion import torques
        robot, t = Delta(), np.arange(200_000) / 1000.0
        w, a = 2 * np.pi * np.array([0.31, 0.47, 0.73]), np.array([0.4, 0.5, 0.45])
        s, c = np.sin(w * t[:, None]), np.cos(w * t[:, None])
        th = robot.ik(np.array([0.0, 0.0, 0.75])) + a * s
        u = torques(robot, th, a * w * c, -a * w ** 2 * s)
        identify(Log(Path("short"), t[:20000], th[:20000], u[:20000], 1000.0), robot)
        base = peak()
        identify(Log(Path("long"), t, th, u, 1000.0), robot)
    """)
    print(f"identify, 200,000 rows: peak RSS +{growth:.0f} MB")
    assert growth < 90


def test_a_long_log_is_read_block_by_block(tmp_path):
    # 300,000 rows: ~100 MB more when the text and its lines are held whole, ~25 MB block by block
    t = np.arange(300_000) / 1000.0
    cols = [t] + [np.sin((j + 1) * t) for j in range(6)]
    log = tmp_path / "log.csv"
    np.savetxt(
        log,
        np.column_stack(cols),
        delimiter=",",
        fmt="%.17g",
        header="t,theta1,theta2,theta3,u1,u2,u3",
        comments="",
    )
    growth = peak_growth(f"""
        from deltactl.identification.logs import read_log
        log = read_log({str(log)!r})
        assert log.theta.shape == (300_000, 3)
    """)
    print(f"read_log, 300,000 rows: peak RSS +{growth:.0f} MB")
    assert growth < 50


def test_a_bad_line_in_a_later_block_is_named(tmp_path, monkeypatch):
    from deltactl.identification import logs

    monkeypatch.setattr(logs, "READ_BLOCK", 4)
    lines = ["t,theta1,theta2,theta3,u1,u2,u3"] + [f"{k / 1000},0,0,0,0,0,0" for k in range(12)]
    lines[9] = "0.008,0,x,0,0,0,0"
    (tmp_path / "log.csv").write_text(
        "\n".join(lines[:5] + [""] + lines[5:]) + "\n"
    )  # a blank line 6
    with pytest.raises(InvalidInput, match="line 11 has a non-numeric value 'x' in column theta2"):
        logs.read_log(tmp_path / "log.csv")


def test_a_report_links_an_animation_too_large_to_embed(tmp_path, monkeypatch):
    from deltactl.visual import report
    from tests.unit.test_animation import write_circle_run

    run = write_circle_run(tmp_path / "run", duration=1.0, rate=100.0)
    (run / "animation.gif").write_bytes(b"GIF89a" + bytes(5000))  # newer than the run: not redrawn
    monkeypatch.setattr(report, "EMBED_MAX", 4000)
    page = report.write_report(run).read_text()
    assert 'src="animation.gif"' in page and "too large to embed" in page
    assert "R0lGODlh" not in page  # the GIF's base64 (of "GIF89a") is not in the page
