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
  (:func:`markdown_html`) and ``summary.png``;
- ``plan.json`` (``deltactl plan``): its figures of merit as a table, ``figure.png`` and the
  animation of the planned motion.
- ``identified.json`` (``deltactl identify``, registered by :mod:`deltactl.identification.output`):
  ``identified.md`` rendered and ``figure.png``.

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
            atomic_write(out, _page(title, name, folder, sections))
            return out
    markers = ", ".join(m for _, m, _ in KINDS)
    raise InvalidInput(f"{folder} is not a results folder of deltactl (it holds none of {markers})")


# -- kinds -----------------------------------------------------------------------------------------------

@kind("comparison", "comparison.json")
def _comparison(folder, animation):
    table = read_json(folder / "comparison.json")
    if not isinstance(table, dict) or not table or not all(isinstance(r, dict) for r in table.values()):
        raise InvalidInput(f"{folder / 'comparison.json'} is not a table of runs; rerun `deltactl compare`")
    records = {LABELS.get(n, n): r for n, r in table.items()}
    figures = [("Comparison", [_image(folder / "comparison.png", "Errors and torques of the controllers")]),
               ("Each controller", [_image(folder / n / "figure.png", f"{LABELS.get(n, n)}: platform path, "
                                           "tracking errors, torques") for n in table])]
    return f"Controller comparison: {', '.join(records)}", _runs_sections(folder, records, figures, animation)


@kind("run", "metrics.json")
def _run(folder, animation):
    rec = read_json(folder / "metrics.json")
    if not isinstance(rec, dict):
        raise InvalidInput(f"{folder / 'metrics.json'} is not a run's record; rerun `deltactl simulate`")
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
    body = markdown_html(summary.read_text(encoding="utf-8"), shift=2) if summary.is_file() else \
        _missing(summary)
    sections = [_section("Summary", body),
                _section("Distributions", _image(folder / "summary.png", "Metrics over the samples")),
                _section("Options", _kv_table(rec))]
    return "Monte-Carlo sweep", sections


@kind("plan", "plan.json")
def _plan(folder, animation):
    rec = read_json(folder / "plan.json")
    sections = [_section("Horizon", _kv_table(rec)),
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
        from deltactl.visual.animation import animate

        try:
            animate(folder)
        except InvalidInput as exc:
            return f'<p class="missing">No animation: {html.escape(str(exc))}</p>'
    caption = "The robot as the compiled model places it, paths and joint torques"
    if gif.is_file() and gif.stat().st_size > EMBED_MAX:  # linked, not copied into the page (memory)
        return (f'<figure><img class="wide" src="animation.gif" alt="{caption}"><figcaption>{caption} '
                f"(animation.gif beside this page: {gif.stat().st_size / 1e6:.0f} MB, too large to embed)"
                "</figcaption></figure>")
    return _image(gif, caption, wide=True)


# -- Markdown (the subset summary.md uses) ---------------------------------------------------------------

def _inline(text):
    s = html.escape(text, quote=False)
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
    return re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<em>\1</em>", s)


def _md_table(lines):
    def cells(line):
        return [c.strip() for c in line.strip().strip("|").split("|")]
    head, rows = cells(lines[0]), [cells(x) for x in lines[1:]]
    align = [""] * len(head)
    if rows and all(re.fullmatch(r":?-{1,}:?", c) for c in rows[0]):
        spec, rows = rows[0], rows[1:]
        align = [' class="num"' if c.endswith(":") and not c.startswith(":") else
                 ' class="mid"' if c.startswith(":") and c.endswith(":") else "" for c in spec]
        align += [""] * (len(head) - len(align))
    out = ['<div class="scroll"><table>', "<thead><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in head)
           + "</tr></thead>", "<tbody>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td{align[i] if i < len(align) else ''}>{_inline(c)}</td>"
                                    for i, c in enumerate(r)) + "</tr>")
    return "\n".join(out + ["</tbody></table></div>"])


def markdown_html(text, shift=0):
    """HTML of Markdown ``text``: headings (``#`` .. ``######``, moved down ``shift`` levels), bullet
    lists (``-``/``*``), paragraphs, pipe tables, ``**bold**``, ``*italic*`` and ``code``; all text escaped.
    """
    out, para, items, table = [], [], [], []

    def flush():
        if para:
            out.append(f"<p>{_inline(' '.join(para))}</p>")
        if items:
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in items) + "</ul>")
        if table:
            out.append(_md_table(table))
        para.clear(), items.clear(), table.clear()

    for line in text.splitlines():
        s = line.strip()
        heading = re.match(r"(#{1,6})\s+(.*)", s)
        if s.startswith("|"):
            if not table:
                flush()
            table.append(s)
        elif heading:
            flush()
            level = min(len(heading.group(1)) + shift, 6)
            out.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif re.match(r"[-*]\s+", s):
            if not items:
                flush()
            items.append(re.sub(r"^[-*]\s+", "", s))
        elif not s:
            flush()
        else:
            if table or items:
                flush()
            para.append(s)
    flush()
    return "\n".join(out)


# -- the page ---------------------------------------------------------------------------------------------

_CSS = """
:root { color-scheme: light; --ink: #1d2430; --muted: #5b6573; --line: #d9dee5; --accent: #1f5fa8; }
* { box-sizing: border-box; }
body { margin: 0; font: 16px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--ink);
       background: #f6f7f9; }
header, main, footer { max-width: 1180px; margin: 0 auto; padding: 0 20px; }
header { padding-top: 24px; }
h1 { font-size: 1.7rem; margin: 0 0 4px; }
.sub { color: var(--muted); margin: 0 0 12px; word-break: break-all; }
nav a { margin-right: 14px; color: var(--accent); text-decoration: none; }
section { background: #fff; border: 1px solid var(--line); border-radius: 8px; padding: 8px 20px 16px;
          margin: 18px 0; }
h2 { font-size: 1.3rem; border-bottom: 1px solid var(--line); padding-bottom: 4px; }
h3 { font-size: 1.1rem; margin: 16px 0 6px; }
h4 { font-size: 1rem; margin: 14px 0 6px; }
.scroll { overflow-x: auto; }
.grid { display: flex; flex-wrap: wrap; gap: 4px 28px; align-items: flex-start; }
.grid h4 { margin: 8px 0 0; }
table { border-collapse: collapse; font-size: 0.9rem; margin: 6px 0 10px; }
th, td { border: 1px solid var(--line); padding: 4px 10px; text-align: left; vertical-align: top; }
th { background: #eef1f5; }
tbody tr:nth-child(even) { background: #fafbfc; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.mid { text-align: center; }
figure { margin: 10px 0 18px; }
img { display: block; max-width: min(100%, 980px); height: auto; border: 1px solid var(--line); }
img.wide { max-width: 100%; }
figcaption { color: var(--muted); font-size: 0.9rem; margin-top: 4px; }
.missing { color: #9a3412; }
code { background: #eef1f5; padding: 0 3px; border-radius: 3px; }
footer { color: var(--muted); font-size: 0.85rem; padding-bottom: 24px; }
"""


def _page(title, kind_name, folder, sections):
    nav = " ".join(f'<a href="#{m.group(1)}">{m.group(2)}</a>'
                   for m in (re.match(r'<section id="([^"]+)">\n<h2>(.*?)</h2>', s) for s in sections) if m)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; img-src data:; style-src 'unsafe-inline'">
<title>{html.escape(title)} — deltactl report</title>
<style>{_CSS}</style>
</head>
<body>
<header>
<h1>{html.escape(title)}</h1>
<p class="sub">deltactl {html.escape(kind_name)} results: {html.escape(str(folder.resolve()))}</p>
<nav>{nav}</nav>
</header>
<main>
{chr(10).join(sections)}
</main>
<footer>Written by deltactl {html.escape(__version__)}; one self-contained file (images embedded).</footer>
</body>
</html>
"""

