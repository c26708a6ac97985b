"""The HTML of ``report.html``: Markdown (the subset deltactl's pages use) and the page around it."""

import html
import re

from deltactl._version import __version__

__all__ = ["markdown_html", "page", "CSS", "CSP"]

#: Nothing but the page's own images and style: embedded images, and an animation too large to
#: embed linked beside the page (``animation.gif``).
CSP = "default-src 'none'; img-src data: 'self' file:; style-src 'unsafe-inline'"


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

CSS = """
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


def page(title, kind_name, folder, sections):
    nav = " ".join(f'<a href="#{m.group(1)}">{m.group(2)}</a>'
                   for m in (re.match(r'<section id="([^"]+)">\n<h2>(.*?)</h2>', s) for s in sections) if m)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="{CSP}">
<title>{html.escape(title)} — deltactl report</title>
<style>{CSS}</style>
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

