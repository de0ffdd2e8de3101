"""The studies under ``studies/`` are valid sweeps of the size their README says.

Every sweep file parses and every configuration builds (what ``asf sweep`` checks before it
runs anything); its number of configurations and runs is the one ``studies/README.md`` gives.
Running them is the studies' job (``bash studies/run_all.sh``), not the tests'.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from asf.experiments import load_sweep

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies"
README = (STUDIES / "README.md").read_text(encoding="utf-8")
#: ``| `detector/named.toml` | ... | 56 × 25 (1,400 runs) | ...``
ROW = re.compile(r"^\| `(?P<file>[\w/-]+\.toml)` \|[^|]*\| (?P<n>[\d,]+) × (?P<runs>\d+) \(", re.M)
ROWS = {m["file"]: (int(m["n"].replace(",", "")), int(m["runs"])) for m in ROW.finditer(README)}


def test_the_readme_lists_every_sweep_file() -> None:
    files = sorted(str(p.relative_to(STUDIES)) for p in STUDIES.glob("*/*.toml"))
    assert files, "no sweep files under studies/"
    assert sorted(ROWS) == files


@pytest.mark.parametrize("name", sorted(ROWS))
def test_a_study_is_a_valid_sweep_of_its_stated_size(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(ROOT))  # the studies name studies.methods:NAME
    monkeypatch.chdir(ROOT)
    sweep = load_sweep(STUDIES / name)
    n_configs, runs = ROWS[name]
    assert len(sweep.specs) == n_configs
    assert {s.n_runs for s in sweep.specs} == {runs}
