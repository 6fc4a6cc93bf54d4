"""The test tiers (cerebra.testsupport.tiers) and the duration log (cerebra.testsupport.durations)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from cerebra.testsupport import tiers
from cerebra.testsupport.durations import render
from cerebra.testsupport.tiers import TIERS, UnitTierError, covers, tiers_of

ROOT = Path(__file__).resolve().parents[2]
TESTPATHS = ("services", "cli", "tests")


def test_the_longest_entry_wins_and_a_test_entry_covers_its_parameters() -> None:
    assert tiers_of("services/cerebellum/tests/test_cerebellum_units.py::test_x") == ("unit",)
    noisy = "cli/tests/test_cli_help.py::test_help_exits_0_without_a_traceback"
    assert tiers_of(noisy + "[eval]") == ("process",)
    assert tiers_of("cli/tests/test_cli_help.py::test_other") == ("unit",)
    assert tiers_of("tests/compose/test_stack_suite.py::test_a") == ("process",)   # local stack in make test
    assert tiers_of("tests/compose/test_compose_containers.py::test_a") == ("compose",)
    assert tiers_of("nowhere/test_x.py::test_y") is None
    assert not covers("cli/tests/test_cli_help.py", "cli/tests/test_cli_help_more.py::test_a")


def test_every_test_file_has_a_tier() -> None:
    files = sorted(p.relative_to(ROOT).as_posix() for top in TESTPATHS for p in (ROOT / top).rglob("test_*.py")
                   if ".venv" not in p.parts)
    assert len(files) > 100
    missing = [f for f in files if tiers_of(f) is None]
    assert not missing, f"give these files a tier in cerebra/testsupport/tiers.py (TIERS): {missing}"


def test_every_entry_names_a_file_that_exists_and_only_tier_markers() -> None:
    for key, marks in TIERS.items():
        path = ROOT / key.split("::", 1)[0]
        assert path.exists(), f"TIERS names {key}, which does not exist"
        assert marks and set(marks) <= set(tiers.TIER_MARKERS), (key, marks)
        assert "unit" not in marks or marks == ("unit",), f"{key}: unit means none of the others"


def test_a_unit_test_that_starts_a_process_fails_naming_the_program() -> None:
    # This test is in the unit tier itself, so the guard is armed right now.
    with pytest.raises(UnitTierError, match=r"starts `true`.*process"):
        subprocess.run(["true"], check=False)


def test_the_duration_log_lists_the_slowest_tests_first_then_files_by_total() -> None:
    per_test = {"a/test_x.py::t1": 1.0, "a/test_x.py::t2": 4.0, "b/test_y.py::t3": 3.0}
    text = render(per_test, 9.5, "header", slowest=2)
    lines = text.splitlines()
    assert lines[0] == "# header" and "3 tests, 8.0 s in tests, 9.5 s wall" in lines[1]
    assert lines[3].endswith("a/test_x.py::t2") and lines[4].endswith("b/test_y.py::t3")
    assert "t1" not in text.split("# files")[0]
    assert lines[-2].split() == ["5.00", "a/test_x.py"] and lines[-1].split() == ["3.00", "b/test_y.py"]


def test_the_deadline_scale_comes_from_one_variable_and_refuses_nonsense(monkeypatch: pytest.MonkeyPatch) -> None:
    from cerebra.common.polling import SCALE_ENV, deadline_scale

    monkeypatch.delenv(SCALE_ENV, raising=False)
    assert deadline_scale() == 1.0
    monkeypatch.setenv(SCALE_ENV, "2.5")
    assert deadline_scale() == 2.5
    for bad in ("zero", "0", "-1"):
        monkeypatch.setenv(SCALE_ENV, bad)
        with pytest.raises(ValueError, match=SCALE_ENV):
            deadline_scale()
