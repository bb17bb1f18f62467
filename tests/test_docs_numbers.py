"""The docs' quoted numbers come from scripts/docs_numbers.py (issue 15): run on a small search,
it rewrites the marked block with the counts of that very search and leaves the rest alone."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from hydromanip.cli import main

REPO = Path(__file__).resolve().parent.parent


def _script():
    spec = importlib.util.spec_from_file_location(
        "docs_numbers", REPO / "scripts" / "docs_numbers.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: A small search (~25 placements): the optimize blocks are made from it in the tests.
SMALL = "--quick --grid 2 --maxiter 1 --refine 2 --index-refine 1 --workers 1"
OPTIMIZE_BLOCKS = ("optimize", "optimize-spearman", "optimize-paper", "optimize-rates")


@pytest.fixture(scope="module")
def small_search(tmp_path_factory):
    """(summary.json of ``hydromanip optimize SMALL``, docs/optimize.md's three blocks rewritten
    by the script from the same search as the default, quick and longer one)."""
    tmp = tmp_path_factory.mktemp("optimize")
    docs = tmp / "docs"
    docs.mkdir()
    blocks = "".join(
        f"<!-- numbers:{n} -->\nold 443\n<!-- /numbers:{n} -->\n" for n in OPTIMIZE_BLOCKS
    )
    (docs / "optimize.md").write_text(f"before\n{blocks}after\n")
    argv = ["--docs", str(docs), "--blocks", *OPTIMIZE_BLOCKS]
    argv += [a for k in ("optimize", "quick", "long") for a in (f"--{k}-args", SMALL)]
    assert _script().main(argv) == 0
    assert main(["optimize", *SMALL.split(), "--quiet", "--out", str(tmp / "o")]) == 0
    return json.loads((tmp / "o" / "summary.json").read_text()), (docs / "optimize.md").read_text()


def _block(text: str, name: str) -> str:
    m = re.search(rf"<!-- numbers:{name} -->\n(.*?)\n<!-- /numbers:{name} -->", text, re.S)
    assert m, f"no block {name}"
    return m[1]


def _rows(block: str) -> list[list[str]]:
    """The cells of each row of the Markdown table in ``block`` (header and rule included)."""
    return [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in block.splitlines()
        if line.startswith("|")
    ]


def test_the_optimize_block_is_rewritten_from_the_runs(small_search):
    _, text = small_search
    assert "<!-- numbers:optimize -->" in (REPO / "docs" / "optimize.md").read_text()
    assert text.startswith("before\n<!-- numbers:optimize -->\n") and text.endswith(
        "\n<!-- /numbers:optimize-rates -->\nafter\n"
    )
    assert "old 443" not in text and f"hydromanip optimize {SMALL}" in text
    m = re.search(
        r"(\d+) placements evaluated at 25 Hz x 1 lap, (\d+) reachable, (\d+) feasible", text
    )
    assert m, text
    evaluated, reachable, feasible = map(int, m.groups())
    assert evaluated >= reachable >= feasible and evaluated > 0
    assert re.search(r"at commit \w+", text)


def _f(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def test_the_optimize_tables_are_the_searchs_numbers(small_search):
    # Issue 25 item 9: docs/optimize.md's Spearman table and the paper's directions come from
    # the search's summary.json (here the same small search as default and longer search).
    summary, text = small_search
    sp = summary["spearman"]
    rows = _rows(_block(text, "optimize-spearman"))
    assert (
        f"rho, feasible ({sp['n_feasible']})" in rows[0] and f"rho, all ({sp['n_all']})" in rows[0]
    )
    optima = {r["measure"]: r for r in summary["index_optima"]}
    shown = [m for m in optima if not m.startswith("mpe_nl_")]
    assert len(rows) == 2 + len(shown) == 14
    for m, cells in zip(shown, rows[2:], strict=True):
        ellipsoid, name = m.split("_")
        assert cells[0].lower() == f"{ellipsoid} {name}"
        r = optima[m]
        expected = [_f(sp["feasible"][m], "+.3f"), _f(sp["all"][m], "+.3f"), r["direction"] or "-"]
        expected.append(_f(r["ratio_to_optimum"], ".3f"))
        assert cells[1:5] == expected and cells[6:8] == [expected[0], expected[3]], cells
    paper = _rows(_block(text, "optimize-paper"))
    ratios = [summary["paper"]["text"], *summary["paper"]["table2"]]
    assert len(paper) == 2 + len(ratios) == 7
    for cells, r in zip(paper[2:], ratios, strict=True):
        x = _f(r["ratio_to_optimum"], ".3f")
        assert cells[1] == f"{x} ({x})"
    for r in summary["paper"]["table2"]:
        sign = {1: "+", -1: "-", 0: "0"}[r["found_sign"]]
        assert f"{r['measure'].split('_')[1]} {sign} (table 2: " in text.lower()


def _mask(cell: str) -> str:
    """``cell`` with its numbers "#"; a cell of values only (a number, a range, "1.0 (1.1)",
    "-" for none, a direction "min" or "max") is "#"."""
    masked = re.sub(r"[+-]?\d+(\.\d+)?", "#", cell)
    return "#" if set(masked) <= set("#-() ") or masked in ("min", "max") else masked


def test_the_committed_optimize_tables_have_the_scripts_form(small_search):
    """The committed tables are the script's, made with its default searches: the same rows
    and columns as a fresh block (numbers masked). Their numbers take the full searches to
    check (~6 minutes): ``python scripts/docs_numbers.py --blocks optimize-spearman
    optimize-paper optimize-rates`` rewrites them."""
    _, fresh = small_search
    committed = (REPO / "docs" / "optimize.md").read_text()
    searches = _script().SEARCHES
    defaults = " and ".join(f"`hydromanip optimize {searches[k]}`" for k in ("optimize", "long"))
    for name in ("optimize-spearman", "optimize-paper", "optimize-rates"):
        old, new = _block(committed, name), _block(fresh, name)
        made = (
            old.startswith(defaults + " (made by")
            if name != "optimize-rates"
            else (f"the optimum of `hydromanip optimize {searches['optimize']}` (made by" in old)
        )
        assert made, f"{name}: not made from the default searches"
        masked = [[_mask(c) for c in row] for row in _rows(old)]
        assert masked == [[_mask(c) for c in row] for row in _rows(new)], name


def test_the_search_rate_table_converges_as_the_docs_say(small_search):
    # docs/optimize.md, "Search rate": one lap at 25 Hz is within 1e-3 of 500 Hz x 2 laps, and
    # one lap at 500 Hz within 1e-9 (whole laps of a periodic motion), at both placements.
    _, text = small_search
    rows = _rows(_block(text, "optimize-rates"))
    assert [r[0] for r in rows[2:]] == ["500 Hz x 1 lap", "200 Hz", "100 Hz", "50 Hz", "25 Hz"]
    gaps = [[float(c) for c in r[1:]] for r in rows[2:]]
    assert all(0 <= g < 1e-9 for g in gaps[0]) and all(0 <= g < 1e-3 for r in gaps for g in r)


def test_the_own_arm_table_is_the_one_erd_circles_prints(tmp_path):
    # The block is rewritten from scripts/erd_circles.py's table, here of two arms that get no
    # circle in space (at once); the committed one has the same columns and lists the
    # script's default arms.
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "own_arm.md").write_text(
        "before\n<!-- numbers:erd-circles -->\nold\n<!-- /numbers:erd-circles -->\nafter\n"
    )
    names = ["double_pendulum", "asr_twodof"]
    argv = ["--docs", str(docs), "--blocks", "erd-circles", "--erd-robots", " ".join(names)]
    assert _script().main(argv) == 0
    text = (docs / "own_arm.md").read_text()
    assert text.startswith("before\n") and text.endswith("\nafter\n") and "old" not in text
    rows = _rows(_block(text, "erd-circles"))
    assert [r[0] for r in rows[2:]] == names
    assert all(
        r[4].startswith("none: the task has 3 axes (xyz) but the arm has 2") for r in rows[2:]
    )
    default = _script().ERD_ROBOTS
    committed = _block((REPO / "docs" / "own_arm.md").read_text(), "erd-circles")
    assert committed.startswith(f"`python scripts/erd_circles.py {default}` (made by")
    assert _rows(committed)[:2] == rows[:2]
    assert list(dict.fromkeys(r[0] for r in _rows(committed)[2:])) == default.split()


def _fenced(text: str, name: str) -> str:
    """The fenced output inside block ``name`` of ``text`` (the command's printout)."""
    m = re.search(
        rf"<!-- numbers:{name} -->\n.*?```\n(.*?)```\n.*?<!-- /numbers:{name} -->", text, re.S
    )
    assert m, f"no block {name} with a fenced printout"
    return m[1]


def test_the_run_and_reproduce_tables_in_the_docs_are_what_the_commands_print(tmp_path):
    # Issue 25 item 9: the default run's correlation table (README, docs/physics.md) and
    # reproduce's table (docs/reproduce.md) are regenerated by the script; here they are
    # regenerated into copies and must equal the committed ones (seeded: the same numbers).
    docs = tmp_path / "docs"
    docs.mkdir()
    files = {"README.md": tmp_path / "README.md"}
    files |= {f"docs/{n}": docs / n for n in ("physics.md", "reproduce.md", "optimize.md")}
    for rel, copy in files.items():
        copy.write_text((REPO / rel).read_text())
    argv = ["--docs", str(docs), "--readme", str(files["README.md"])]
    assert _script().main([*argv, "--blocks", "run-correlations", "reproduce"]) == 0
    for rel, name in (
        ("README.md", "run-correlations"),
        ("docs/physics.md", "run-correlations"),
        ("docs/reproduce.md", "reproduce"),
    ):
        fresh = _fenced(files[rel].read_text(), name)
        assert fresh == _fenced((REPO / rel).read_text(), name), f"{rel} is stale: rerun the script"
    table = _fenced(files["README.md"].read_text(), "run-correlations")
    assert "mpe_condition" in table and "undecided" in table
