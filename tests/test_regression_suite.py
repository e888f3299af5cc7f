"""The render regression: every case in configs/ci against its goldens in golden/.

One test per case, through the suite API (no subprocess). A failure prints the same
report as `oceanwarp regress`: the broken rules, the worst pixel, the artefact files,
and the commands to rerun the frame and to accept it. Skipped only while
golden/manifest.json does not exist (before the first `make golden`).
"""

from __future__ import annotations

import pytest

from oceanwarp.regress import report, suite

from .conftest import ROOT

CASES_DIR = ROOT / "configs" / "ci"
GOLDEN = ROOT / "golden"
MANIFEST = GOLDEN / suite.MANIFEST
CASES = [p.stem for p in suite.case_files(CASES_DIR)]


def test_there_are_cases():
    assert len(CASES) >= 10, CASES


@pytest.mark.parametrize("name", CASES)
def test_case_matches_golden(name, tmp_path):
    if not MANIFEST.is_file():
        pytest.skip(f"{MANIFEST.relative_to(ROOT)} does not exist yet: bless the goldens "
                    "with `make golden` (oceanwarp regress, then oceanwarp bless "
                    "--all-cases --all -m ...)")
    cases = suite.load_cases(CASES_DIR, [name])
    out = tmp_path / "regress"
    results = suite.run(cases, GOLDEN, out, flags={"out": out})
    if results["status"] != suite.PASS:
        pytest.fail(report.summary(results), pytrace=False)
