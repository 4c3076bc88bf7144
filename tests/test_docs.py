"""The numbers in docs/ are the code's: generated blocks, recomputed and compared."""

import dataclasses
import functools
import importlib.util
import re
import sys

import pytest
from conftest import ROOT


@functools.cache
def regenerate():
    """docs/regenerate.py, which is a script, not a package module."""
    spec = importlib.util.spec_from_file_location("regenerate", ROOT / "docs" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["regenerate"] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


# Tables of settings and definitions, not of results: they may carry numbers outside a block.
SETTINGS_TABLES = ("| choice | value | why |", "| controller | what it is | design point / tuning |")


def _outside_blocks(text: str) -> str:
    return re.sub(r"<!-- generated: (\w+) -->.*?<!-- end: \1 -->", "", text, flags=re.S)


def test_every_block_has_its_markers_and_every_result_table_is_generated():
    module = regenerate()
    for block in module.BLOCKS:
        assert block.kind in module.KINDS
        module.read_block(block)  # raises, naming the block, if a marker is missing
    for path in sorted((ROOT / "docs").glob("*.md")):
        tables = re.findall(r"((?:^\|.*\|\n)+)", _outside_blocks(path.read_text()), flags=re.M)
        for table in tables:
            header, _, *body = table.splitlines()
            if header in SETTINGS_TABLES:
                continue
            assert not any(re.search(r"\d", row) for row in body), f"{path.name}: hand-written table {header}"


def test_check_reports_a_block_that_differs_from_the_code():
    module = regenerate()
    block = next(b for b in module.BLOCKS if b.name == "theodorsen_point")
    assert module.check([block]) == []
    wrong = dataclasses.replace(block, make=lambda run: block.make(run).replace("V_c = 2.09", "V_c = 2.19"))
    (difference,) = module.check([wrong])
    assert "theodorsen_point" in difference and "2.19" in difference


def test_check_allows_only_a_last_digit_that_a_rounding_boundary_flips():
    regenerate()  # puts docs.regen on the path
    from docs.regen.engine import same_up_to_the_last_digit as same

    row = "| ∞ | 40 | 4 c | 2.0974 | +0.32 % | 0.3023 | 0.0980 |"
    assert same(row, row.replace("0.0980", "0.0981")) and same(row, row.replace("2.0974", "2.0973"))
    for changed in ("0.0982", "0.098", "0.09800"):  # two units, or another precision
        assert not same(row, row.replace("0.0980", changed)), changed
    assert not same(row, row.replace("+0.32", "−0.32"))  # a sign is text
    assert not same(row, row.replace("| 40 |", "| 41 |"))  # an integer (a count, N_el) is text
    assert not same(row, row.replace("4 c", "8 c")) and not same(row, row + "\n| more |")


def test_unknown_block_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        regenerate().main(["--only", "wagner", "nonsense"])
    assert exit_.value.code == 2 and "unknown block(s) nonsense" in capsys.readouterr().err


@pytest.mark.slow
def test_the_numbers_quoted_in_docs_are_what_the_code_produces():
    module = regenerate()
    checked = [b for b in module.BLOCKS if b.kind == "checked"]
    run = module.Run(figures=False)
    differences = module.check(checked, run)
    assert not differences, "\n".join(differences) + "\n(regenerate with: python docs/regenerate.py)"
    # the validation split those blocks quote (every tier, 2000 steps an episode): the ideal and
    # realistic tiers' released policies (with the LQG, if residual) succeed on every fluttering
    # case and rest at zero pitch there
    from agents.baselines import committed_controller

    result = run.evaluation
    for tier in ("ideal", "realistic"):
        learned = committed_controller(tier).name
        for case in (c for c in result.cases if c.tier == tier and c.fluttering):
            for score in case.scores[learned]:
                assert score.success, (tier, case.description, score)
                assert abs(score.regulation.pitch_offset) <= 0.0005, (tier, case.description, score.regulation)
