"""The docs' quoted numbers come from scripts/docs_numbers.py (issue 15): run on a small search,
it rewrites the marked block with the counts of that very search and leaves the rest alone."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _script():
    spec = importlib.util.spec_from_file_location(
        "docs_numbers", REPO / "scripts" / "docs_numbers.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_optimize_block_is_rewritten_from_the_runs(tmp_path):
    docs = tmp_path / "docs"
    docs.mkdir()
    original = (REPO / "docs" / "optimize.md").read_text()
    assert "<!-- numbers:optimize -->" in original  # the real docs carry the block
    (docs / "optimize.md").write_text(
        "before\n<!-- numbers:optimize -->\nold 443\n<!-- /numbers:optimize -->\nafter\n"
    )
    small = "--quick --grid 2 --maxiter 1 --refine 2 --index-refine 1 --workers 1"
    assert (
        _script().main(["--docs", str(docs), "--optimize-args", small, "--quick-args", small]) == 0
    )
    text = (docs / "optimize.md").read_text()
    assert text.startswith("before\n<!-- numbers:optimize -->\n") and text.endswith(
        "\n<!-- /numbers:optimize -->\nafter\n"
    )
    assert "old 443" not in text and f"hydromanip optimize {small}" in text
    m = re.search(
        r"(\d+) placements evaluated at 25 Hz x 1 lap, (\d+) reachable, (\d+) feasible", text
    )
    assert m, text
    evaluated, reachable, feasible = map(int, m.groups())
    assert evaluated >= reachable >= feasible and evaluated > 0
    assert re.search(r"at commit \w+", text)
