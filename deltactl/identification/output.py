"""The files of ``deltactl identify``: ``identified.json``, ``identified.md`` and ``figure.png``, whole or not at all.

``identified.json`` is the layout of ``docs/conventions.md``::

    {"base_parameters": {name: {"value": v, "std": s}}, "parameters": {name: v},
     "residual_rms_Nm": r, "validation_rms_Nm": r2}

(``validation_rms_Nm`` null without a validation log; a physical parameter that cannot be
recovered is null).  ``identified.md`` says the same for a person, with the combinations,
relative standard deviations, the filter, the excitation measures and the assumption;
``figure.png`` compares the measured and the predicted torques per joint (on the
validation log when there is one).  The folder is staged and swapped in whole
(:class:`deltactl.fileio.StagedFolder`); ``deltactl report DIR`` renders it.
"""

import io
from pathlib import Path

import numpy as np

from deltactl._version import __version__
from deltactl.contract import BASE_PARAMETERS
from deltactl.errors import InvalidInput
from deltactl.fileio import Layout, StagedFolder, atomic_write
from deltactl.identification.estimate import ASSUMPTION, PHYSICAL_NAMES
from deltactl.jsonio import dumps, versions
from deltactl.visual.report import _image, _section, kind, markdown_html
from deltactl.visual.runs import read_json

__all__ = ["IDENTIFY_LAYOUT", "record", "markdown", "plot_torques", "robot_file_text",
           "write_identification"]

#: The files ``deltactl identify`` writes (and ``deltactl report`` adds).
IDENTIFY_LAYOUT = Layout(("identified.json", "identified.md", "figure.png", "robot.toml",
                          "report.html"), marker="identified.json", command="identify")
_UNITS = {"m1": "kg", "m2": "kg", "mP": "kg", "I1": "kg m^2", "I2": "kg m^2", "damping": "N m s/rad",
          "coulomb_friction": "N m"}


def record(ident):
    """The content of ``identified.json`` (see the module notes)."""
    return {"base_parameters": ident.base_parameters(),
            "parameters": {n: (None if ident.parameters[n] is None else float(ident.parameters[n]))
                           for n in PHYSICAL_NAMES},
            "residual_rms_Nm": float(ident.residual_rms),
            "validation_rms_Nm": None if ident.validation_rms is None else float(ident.validation_rms),
            "versions": versions()}


def markdown(ident, log, validate=None, robot_name="paper"):
    """``identified.md``: the estimate, its precision, how it was made, and the physical parameters."""
    rows, p = ident.rows, ident.robot.params
    lines = [f"# Identified base parameters of {log.path.name}", "",
             f"Log: {log.path} ({len(log.t)} samples at {log.rate:g} Hz, {log.t[-1] - log.t[0]:.3g} s). Robot "
             f"geometry: `--robot {robot_name}` (L1 = {p.L1:g} m, L2 = {p.L2:g} m, R = {p.R:g} m, r = {p.r:g} m, "
             f"N = {p.gear_ratio:g}, v_s = {p.coulomb_velocity:g} rad/s).", "",
             "| base parameter | combination | value | std | relative std | unit |", "|---|---|---:|---:|---:|---|"]
    for (name, unit, text), v, s in zip(BASE_PARAMETERS, ident.beta, ident.std):
        rel = f"{100 * s / abs(v):.3g} %" if v != 0 else "—"
        lines.append(f"| {name} | {text} | {v:.6g} | {s:.3g} | {rel} | {unit} |")
    worst = int(np.argmax(ident.inflation))
    lines += ["", f"- Residual RMS (filtered torques minus the model's, over the log): "
              f"**{ident.residual_rms:.4g} N m**; noise per joint from the first pass: "
              + ", ".join(f"{s:.3g}" for s in ident.sigma) + " N m.",
              "- Validation RMS: " + (f"**{ident.validation_rms:.4g} N m** on {validate.path} "
                                      f"({len(validate.t)} samples)." if validate is not None else
                                      "no validation log (`--validate LOG2.csv`)."),
              f"- Filter: Butterworth of order 4 at {ident.cutoff:g} Hz, forwards and backwards (no phase), on the "
              f"angles and, the same, on the regressor and the torques; {rows.edge} samples dropped at each end; "
              f"a row every {rows.step} samples ({len(rows.t)} rows per joint).",
              f"- Excitation: condition number of the weighted regressor with unit-norm columns "
              f"{ident.condition:.3g}; largest variance inflation {ident.inflation[worst]:.3g} "
              f"({BASE_PARAMETERS[worst][0]}).", "",
              "## Physical parameters", "", f"Assumption: {ASSUMPTION}. `mP` is the platform's whole point mass "
              "(payload included). The torques depend only on the base parameters, so the assumption only splits "
              "them; it does not change the model.", "", "| parameter | value | unit |", "|---|---:|---|"]
    for n in PHYSICAL_NAMES:
        v = ident.parameters[n]
        lines.append(f"| {n} | {'cannot be recovered' if v is None else f'{v:.6g}'} | {_UNITS[n]} |")
    lines += [""] + [f"- Not recovered: {why}." for why in ident.problems]
    lines += ["", f"deltactl {__version__}", ""]
    return "\n".join(lines)


#: Points per curve of the torque figure: a longer log is drawn as the envelope of its bins (no
#: visible difference at the figure's 1,210 pixel columns, and memory independent of its length).
PLOT_POINTS = 8000


def _envelope(t, y):
    """``(t, y)``, or for more than :data:`PLOT_POINTS` samples each bin's minimum and maximum in turn."""
    n = len(t)
    if n <= PLOT_POINTS:
        return t, y
    b = -(-n // (PLOT_POINTS // 2))
    starts = np.arange(0, n, b)
    mids = np.minimum(starts + b // 2, n - 1)
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    return np.column_stack([t[starts], t[mids]]).ravel(), np.column_stack([lo, hi]).ravel()


def plot_torques(ident, validation=False):
    """PNG bytes: measured (filtered) and predicted torques per joint against time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = ident.validation_rows if validation else ident.rows
    pred = rows.Y_all @ ident.beta
    fig = FigureCanvasAgg(Figure(figsize=(11, 7.5), dpi=110)).figure
    axes = fig.subplots(3, 1, sharex=True)
    rms = ident.validation_rms if validation else ident.residual_rms
    fig.suptitle(f"Measured and predicted joint torques ({'validation' if validation else 'identification'} "
                 f"log; RMS difference {rms:.3g} N m)")
    for j, ax in enumerate(axes):
        ax.plot(*_envelope(rows.t_all, rows.u_all[:, j]), color="0.2", lw=1.4, label="measured (filtered)")
        ax.plot(*_envelope(rows.t_all, pred[:, j]), color="tab:orange", lw=1.0, ls="--", label="predicted, Y_base β")
        ax.set_ylabel(f"u{j + 1} (N m)")
        ax.grid(alpha=0.3)
        diff = ax.twinx()
        diff.plot(*_envelope(rows.t_all, rows.u_all[:, j] - pred[:, j]), color="tab:red", lw=0.6, alpha=0.8)
        diff.set_ylabel("difference (N m)", color="tab:red")
        diff.tick_params(axis="y", colors="tab:red")
    axes[0].legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=2, frameon=False, fontsize=9)
    axes[-1].set_xlabel("t (s)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def robot_file_text(ident, robot, log_name="a log"):
    """``robot.toml``: the robot file of ``robot`` (a preset) with the identified values, or None.

    The base parameters are split by :func:`~deltactl.identification.estimate.identified_params`
    (uniform rods; the drive as given; payload in ``mP``; a negative friction estimate taken as 0);
    None if they make no physical robot.  Geometry, gravity, drive, ``coulomb_velocity``, the
    torque limit and the ``[sensing]`` table are ``robot``'s: only the base parameters are
    identified.
    """
    import dataclasses

    from deltactl.errors import InvalidInput
    from deltactl.simulation.robot_spec import robot_toml

    try:
        params = ident.params()
    except InvalidInput:
        return None
    text = robot_toml(dataclasses.replace(robot, params=params))
    head = (f"# identified by deltactl {__version__} from {log_name}: m1, m2, mP, I1, I2, "
            "damping and coulomb_friction\n"
            f"# split from the six base parameters ({ASSUMPTION}); the rest as the robot given\n")
    return head + text


def write_identification(dest, ident, log, validate=None, robot_name="paper", force=False,
                         robot=None):
    """Write the three files (four with ``robot``, a preset: ``robot.toml``) into ``dest`` whole
    or not at all; returns the folder.

    Raises
    ------
    InvalidInput
        If ``dest`` holds results and ``force`` is false, or holds files deltactl did not write.
    """
    staged = StagedFolder(Path(dest), IDENTIFY_LAYOUT)
    staged.check(force)
    with staged:
        atomic_write(staged.path / "identified.json", dumps(record(ident), indent=2) + "\n")
        atomic_write(staged.path / "identified.md", markdown(ident, log, validate, robot_name))
        atomic_write(staged.path / "figure.png", plot_torques(ident, validation=validate is not None))
        text = None if robot is None else robot_file_text(ident, robot, log.path.name)
        if text is not None:
            atomic_write(staged.path / "robot.toml", text)
        return staged.commit()


@kind("identification", "identified.json")
def _identification_page(folder, animation):
    """The report page of an identification folder (registered with ``deltactl report``)."""
    read_json(folder / "identified.json")
    md = folder / "identified.md"
    try:
        body = markdown_html(md.read_text(encoding="utf-8"), shift=1) if md.is_file() else ""
    except UnicodeDecodeError:
        raise InvalidInput(f"{md} is not UTF-8 text; rerun `deltactl identify`") from None
    return "Identified base parameters", [
        _section("Identification", body),
        _section("Torques", _image(folder / "figure.png", "Measured and predicted joint torques"))]
