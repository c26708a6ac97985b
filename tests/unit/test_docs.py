"""The documentation matches the code: the README's tour runs and prints what it says,
the operation counts in docs/model.md are the manifest's, and every link resolves
inside the repository."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _python_blocks(text):
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_tour_runs_and_its_comments_are_right():
    block = _python_blocks((ROOT / "README.md").read_text())[0]
    scope = {}
    exec(compile(block, "README.md", "exec"), scope)  # noqa: S102 - our own README
    np.testing.assert_allclose(scope["theta"], [0.2921] * 3, atol=5e-5)
    assert scope["M"].shape == (3, 3) and scope["A"].shape == (6, 6) and scope["B"].shape == (6, 3)
    assert float(f"{scope['res'].metrics['rms_joint_error_rad']:.3g}") == pytest.approx(1.08e-4, rel=0.01)


def test_the_readme_optimisation_snippet_builds_its_problem():
    block = _python_blocks((ROOT / "README.md").read_text())[1]
    scope = {}
    exec(compile(block, "README.md", "exec"), scope)  # noqa: S102 - our own README
    assert scope["opti"].g.shape == (300, 1)  # 50 intervals x 6 states
    A = scope["sys"].A
    assert A.shape == (6, 6) and sorted(abs(np.linalg.eigvals(A).real))[-1] == pytest.approx(0.81, abs=0.01)


def test_operation_counts_in_the_model_page_are_the_manifests():
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    ops = {k: v["n_instructions"] for k, v in manifest["functions"].items()}
    ops.update({k: v["n_instructions"] for k, v in manifest["derivatives"].items()})
    text = (ROOT / "docs" / "model.md").read_text()
    tables = re.findall(r"(?m)^\| function \| ops .*\n(?:\|.*\n)+", text)
    assert len(tables) == 2
    seen = 0
    for line in "".join(tables).splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[1] == "ops":
            continue
        width = 2 if len(cells) == 4 else 4  # name, ops[, adj1_, fwd1_adj1_] per half row
        for k in range(0, len(cells), width):
            name = re.match(r"`(\w+)`", cells[k]) if cells[k] else None
            if not name:
                continue
            name = name.group(1)
            got = [int(c) for c in cells[k + 1:k + width] if c.isdigit()]
            want = [ops[name]] + ([ops["adj1_" + name], ops["fwd1_adj1_" + name]] if width == 4 else [])
            assert got == want, f"docs/model.md: {name} {got} != manifest {want}"
            seen += 1
    assert seen == len(manifest["functions"]) + len(manifest["derivatives"]) // 2


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_links_resolve_inside_the_repository(page):
    text = page.read_text()
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if re.match(r"[a-z]+://", target):
            continue
        path = (page.parent / target).resolve()
        assert path.exists(), f"{page.name}: link to {target} does not exist"
        assert ROOT in path.parents, f"{page.name}: link to {target} leaves the repository"
    assert "shared/" not in text and "../" not in text.replace("](../", "]("), page.name
