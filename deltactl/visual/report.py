"""``report.html``: one self-contained page a person can open, for any results folder.

:func:`write_report` looks at what the folder holds and writes ``DIR/report.html``
with everything embedded: figures and the animation as base64 ``data:`` URIs, the
style sheet inline, no script, and a Content-Security-Policy that forbids the page
any network or file access, so it shows the same on any machine, offline.

Each kind of results folder is one function, registered with :func:`kind` under
the file that marks it; the first kind whose marker exists builds the page:

- ``comparison.json`` (``deltactl compare``): provenance, the metrics of every
  controller (one row each, the keys of :data:`deltactl.contract.METRIC_KEYS`), the
  options (shared ones once, the others per controller), ``comparison.png``, each
  controller's ``figure.png`` and the side-by-side animation;
- ``metrics.json`` (``deltactl simulate``): the same for one run;
- ``sweep.json`` (``deltactl sweep``): its options, ``summary.md`` rendered as HTML
  (:func:`markdown_html`), marked partial if it names other rows than ``samples.csv`` holds;
- ``plan.json`` (``deltactl plan``): its figures of merit, ``figure.png`` and the animation;
- ``identified.json`` (``deltactl identify``, registered by :mod:`deltactl.identification.output`).

The animation is ``DIR/animation.gif`` when it exists and is newer than the results
it shows, otherwise made there first (:func:`deltactl.visual.animation.animate`, 30 frames
per second, real time).
"""

import base64
import html
import re
from pathlib import Path

from deltactl._version import __version__
from deltactl.contract import METRIC_KEYS
from deltactl.errors import InvalidInput
from deltactl.fileio import atomic_write
from deltactl.visual.html import markdown_html, page
from deltactl.visual.records import comparison_names, plan_record, run_record
from deltactl.visual.runs import LABELS, read_json

__all__ = ["write_report", "kind", "KINDS", "markdown_html"]

#: Registered kinds of results folder, in the order they are tried: (name, marker file, builder).
KINDS = []

_PROVENANCE = ("deltactl_version", "source_hash", "casadi_version")
_MIME = {".png": "image/png", ".gif": "image/gif"}


def kind(name, marker):
    """Register ``build(folder, animation) -> (title, [section html])`` for folders holding ``marker``."""
    def register(build):
        KINDS.append((name, marker, build))
        return build
    return register


def write_report(results_dir, animation=True):
    """Write ``results_dir/report.html`` (atomically) and return its path.

    Parameters
    ----------
    results_dir : path-like
        A folder of ``deltactl simulate``, ``compare``, ``sweep`` or ``plan``.
    animation : bool
        Embed the animation of a simulate or compare folder, making
        ``animation.gif`` first if it is missing.

    Raises
    ------
    InvalidInput
        If ``results_dir`` is not a results folder or one of its files is corrupt.
    """
    folder = Path(results_dir)
    if not folder.is_dir():
        raise InvalidInput(f"{folder} is not a folder: give a results folder of deltactl")
    for name, marker, build in KINDS:
        if (folder / marker).is_file():
            title, sections = build(folder, animation)
            out = folder / "report.html"
            atomic_write(out, page(title, name, folder, sections))
            return out
    markers = ", ".join(m for _, m, _ in KINDS)
    raise InvalidInput(f"{folder} is not a results folder of deltactl (it holds none of {markers})")


# -- kinds -----------------------------------------------------------------------------------------------

@kind("comparison", "comparison.json")
def _comparison(folder, animation):
    table = read_json(folder / "comparison.json")
    names = comparison_names(table, folder)
    records = {LABELS.get(n, n): run_record(table[n], f"{folder / 'comparison.json'} ({n})")
               for n in names}
    figures = [("Comparison", [_image(folder / "comparison.png", "Errors and torques of the controllers")]),
               ("Each controller", [_image(folder / n / "figure.png", f"{LABELS.get(n, n)}: platform path, "
                                           "tracking errors, torques") for n in table])]
    return f"Controller comparison: {', '.join(records)}", _runs_sections(folder, records, figures, animation)


@kind("run", "metrics.json")
def _run(folder, animation):
    rec = run_record(read_json(folder / "metrics.json"), folder / "metrics.json")
    name = (rec.get("options") or {}).get("controller")
    label = LABELS.get(name, name or folder.name)
    figures = [("Figure", [_image(folder / "figure.png", f"{label}: platform path, tracking errors, torques")])]
    return f"Simulation: {label}", _runs_sections(folder, {label: rec}, figures, animation)


def _runs_sections(folder, records, figures, animation):
    """Metrics, animation, figures, provenance and options of simulated runs (``{label: metrics.json}``)."""
    rows = [[lab, *[r.get(k) for k in METRIC_KEYS], r.get("complete")] for lab, r in records.items()]
    notes = [f"<p><strong>{html.escape(lab)}</strong>: {html.escape(str(r['message']))}</p>"
             for lab, r in records.items() if r.get("message")]
    sections = [_section("Metrics", _table(["controller", *METRIC_KEYS, "complete"], rows), *notes)]
    if animation:
        sections.append(_section("Animation", _animation(folder)))
    sections += [_section(title, *images) for title, images in figures]
    sections += [_section("Provenance", _provenance(next(iter(records.values())))),
                 _section("Options", *_options({lab: r.get("options") or {} for lab, r in records.items()}))]
    return sections


@kind("sweep", "sweep.json")
def _sweep(folder, animation):
    rec = read_json(folder / "sweep.json")
    summary = folder / "summary.md"
    try:
        text = summary.read_text(encoding="utf-8") if summary.is_file() else None
        body = _missing(summary) if text is None else markdown_html(text, shift=2)
    except UnicodeDecodeError:
        raise InvalidInput(f"{summary} is not UTF-8 text; rerun `deltactl sweep`") from None
    sections = [_section("Summary", _stale_summary(folder) + body),
                _section("Distributions", _image(folder / "summary.png", "Metrics over the samples")),
                _section("Options", _kv_table(rec))]
    return "Monte-Carlo sweep", sections


def _stale_summary(folder):
    """A warning if ``summary.md`` names other rows than ``samples.csv`` holds (sweep stopped)."""
    summary, rows_file = folder / "summary.md", folder / "samples.csv"
    if not (summary.is_file() and rows_file.is_file()):
        return ""
    m = re.search(r"Computed from (\d+) rows of samples\.csv", summary.read_text(encoding="utf-8"))
    with open(rows_file, "rb") as f:
        rows = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b"")) - 1
    said = f"describes {m.group(1)} rows" if m else "does not say which rows it describes"
    return "" if m and int(m.group(1)) == rows else (
        f'<p class="missing"><strong>Partial</strong>: summary.md {said}, samples.csv holds '
        f"{rows}; rerun the sweep's command to finish and summarise them.</p>")


@kind("plan", "plan.json")
def _plan(folder, animation):
    rec = plan_record(read_json(folder / "plan.json"), folder / "plan.json")
    sections = [_section("Plan", _kv_table(rec)),
                _section("Figure", _image(folder / "figure.png", "The planned motion"))]
    if animation:
        sections.insert(1, _section("Animation", _animation(folder)))
    return "Trajectory plan", sections


# -- building blocks ------------------------------------------------------------------------------------

def _section(title, *parts):
    ident = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")
    return f'<section id="{ident}">\n<h2>{html.escape(title)}</h2>\n' + "\n".join(parts) + "\n</section>"


def _fmt(v):
    """A cell's text: numbers to 4 significant digits, lists joined, None as a dash."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x) for x in v)
    return str(v)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _table(header, rows, raw_header=False):
    """An HTML table; numeric cells right-aligned.  Header names break after underscores."""
    def head(h):
        return h if raw_header else html.escape(h).replace("_", "_<wbr>")
    out = ['<div class="scroll"><table>', "<thead><tr>" + "".join(f"<th>{head(h)}</th>" for h in header)
           + "</tr></thead>", "<tbody>"]
    for row in rows:
        cells = "".join(f'<td class="num">{html.escape(_fmt(v))}</td>' if _is_number(v) else
                        f"<td>{html.escape(_fmt(v))}</td>" for v in row)
        out.append(f"<tr>{cells}</tr>")
    return "\n".join(out + ["</tbody></table></div>"])


def _flatten(d, prefix=""):
    """``{a: {b: 1}}`` -> ``[("a.b", 1)]``, in the dict's order."""
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        out += _flatten(v, key + ".") if isinstance(v, dict) and v else [(key, v)]
    return out


def _grouped(rows, top="options"):
    """``(dotted key, value)`` rows as small tables side by side, one per first key component."""
    groups = {}
    for key, value in rows:
        head, dot, rest = key.partition(".")
        groups.setdefault(head if dot else top, []).append((rest if dot else key, value))
    cards = [f"<div><h4>{html.escape(name)}</h4>{_table(['name', 'value'], items)}</div>"
             for name, items in groups.items()]
    return '<div class="grid">' + "\n".join(cards) + "</div>"


def _kv_table(rec):
    if not isinstance(rec, dict):
        return f"<pre>{html.escape(str(rec))}</pre>"
    return _grouped(_flatten(rec), top="values")


def _options(by_label):
    """Options shared by every run once (grouped), and those that differ as one column per run."""
    flat = {lab: dict(_flatten(o)) for lab, o in by_label.items()}
    keys = list(dict.fromkeys(k for f in flat.values() for k in f))
    missing = object()
    shared = [k for k in keys if len({repr(f.get(k, missing)) for f in flat.values()}) == 1]
    differing = [k for k in keys if k not in shared]
    parts = []
    if differing:
        parts += ["<h3>Per run</h3>", _table(["option", *flat], [(k, *[f.get(k) for f in flat.values()])
                                                                  for k in differing]), "<h3>Shared</h3>"]
    return parts + [_grouped([(k, next(iter(flat.values()))[k]) for k in shared])]


def _provenance(rec):
    rows = [(k, rec.get(k)) for k in _PROVENANCE]
    found = rec.get("versions")
    rows += [(f"{name} (versions)", v) for name, v in (found.items() if isinstance(found, dict) else ())]
    rows.append(("report written by deltactl", __version__))
    return _table(["name", "value"], rows)


def _missing(path):
    return f'<p class="missing">{html.escape(path.name)} is missing from this folder.</p>'


def _image(path, caption, wide=False):
    """``<figure>`` with the image file ``path`` embedded as a data URI (or a note that it is missing)."""
    path = Path(path)
    if not path.is_file():
        return _missing(path)
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    cap = html.escape(caption)
    cls = ' class="wide"' if wide else ""
    return (f'<figure><img{cls} src="data:{_MIME[path.suffix.lower()]};base64,{data}" alt="{cap}">'
            f"<figcaption>{cap} ({html.escape(path.parent.name + '/' + path.name)})</figcaption></figure>")


#: Largest animation embedded in a report (bytes); a larger one (a long run) is linked beside it,
#: so the page is not built around copies of its base64 text.
EMBED_MAX = 20_000_000


def _animation(folder):
    """The folder's ``animation.gif``, made first if missing or older than the results it shows."""
    gif = folder / "animation.gif"
    sources = [f for pattern in ("*.json", "trajectory.csv", "*/trajectory.csv", "*/metrics.json")
               for f in folder.glob(pattern)]
    if not gif.is_file() or gif.stat().st_mtime < max((f.stat().st_mtime for f in sources), default=0):
        from deltactl.progress import Progress
        from deltactl.visual.animation import animate

        try:
            animate(folder, progress=Progress("report: animation"))  # on stderr if it is a terminal
        except InvalidInput as exc:
            return f'<p class="missing">No animation: {html.escape(str(exc))}</p>'
    caption = "The robot as the compiled model places it, paths and joint torques"
    if gif.is_file() and gif.stat().st_size > EMBED_MAX:  # linked, not copied into the page (memory)
        return (f'<figure><img class="wide" src="animation.gif" alt="{caption}"><figcaption>{caption} '
                f"(animation.gif beside this page: {gif.stat().st_size / 1e6:.0f} MB, too large to embed)"
                "</figcaption></figure>")
    return _image(gif, caption, wide=True)
