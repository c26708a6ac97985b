"""Rewrite the operation counts in docs/model.md's two tables from generated/manifest.json.

Run after ``make derive`` changes the counts: ``.venv/bin/python tools/model_page_counts.py``.
Only the numbers after each `function` name change; the tables' layout and the prose stay.
"""

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main():
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    ops = {k: v["n_instructions"] for k, v in manifest["functions"].items()}
    ops.update({k: v["n_instructions"] for k, v in manifest["derivatives"].items()})
    page = ROOT / "docs" / "model.md"
    lines = page.read_text().splitlines(keepends=True)
    out, width = [], None
    for line in lines:
        if line.startswith("| function | ops"):
            width = 4 if "`adj1_`" in line else 2
        elif width and not line.startswith("|"):
            width = None
        elif width and not line.startswith("|---"):
            cells = line.rstrip("\n").strip("|").split("|")
            for k in range(0, len(cells), width):
                name = re.match(r"\s*`(\w+)`", cells[k])
                if name:
                    n = name.group(1)
                    want = [ops[n]]
                    if width == 4:
                        want += [ops["adj1_" + n], ops["fwd1_adj1_" + n]]
                    cells[k + 1:k + width] = [f" {v} " for v in want]
            line = "|" + "|".join(cells) + "|\n"
        out.append(line)
    page.write_text("".join(out))


if __name__ == "__main__":
    main()
