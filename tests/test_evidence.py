"""The README's evidence block and docs/evidence.md are what ``nimscore.evidence`` computes.

The figures of the README block (``README_GROUPS``: the real recordings, the
simulated lake's pings and the simulated survey's depth profile, about a minute) are
computed once per session; the slower groups (the pool, localization, sediment:
minutes) are not recomputed here, their requirements are asserted by their own tests
(tests/test_survey.py, test_localization.py, test_sediment_transfer.py) from the same
constants docs/evidence.md shows.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import nimscore
from nimscore.evidence import LABELS, compute, readme_block, render_markdown, replace_block
from nimscore.evidence.compute import GROUPS
from nimscore.evidence.render import (
    BEGIN,
    END,
    README_FIGURES,
    README_GROUPS,
    block_of,
    markdown_sections,
)

ROOT = Path(__file__).resolve().parents[1]
#: The nimscore under test, with its extension: the checkout's python/nimscore in an
#: editable install, site-packages when CI installs the wheel (python/ has no _core).
PACKAGE = Path(nimscore.__file__).resolve().parent
README = ROOT / "README.md"
DOC = ROOT / "docs" / "evidence.md"


@pytest.fixture(scope="session")
def computed():
    return compute(README_GROUPS)


def test_readme_block_is_current(computed):
    figures, _ = computed
    text = README.read_text(encoding="utf-8")
    assert block_of(text) == readme_block(figures), (
        "README.md's evidence block is stale: python -m nimscore.evidence --write-readme README.md"
    )


def test_docs_evidence_is_current_for_the_computed_groups(computed):
    figures, timings = computed
    want = markdown_sections(render_markdown(figures, timings))
    have = markdown_sections(DOC.read_text(encoding="utf-8"))
    assert set(have) == set(GROUPS), "docs/evidence.md: python -m nimscore.evidence"
    for group in README_GROUPS:
        assert have[group] == want[group], f"docs/evidence.md, {group}: python -m nimscore.evidence"


def test_every_figure_says_its_data_and_rates_their_counts(computed):
    figures, _ = computed
    names = [f.name for f in figures]
    assert len(names) == len(set(names)) and set(README_FIGURES) <= set(names)
    for f in figures:
        assert f.label in LABELS and f.data and f.source, f
        if f.unit == "%" and f.n is not None:
            assert f.k is not None and 0 <= f.k <= f.n and f.value == pytest.approx(f.k / f.n), f
        if "chosen on this recording" in f.data:
            assert f.label == "fitted on the same data", f
    held = [f for f in figures if f.label == "held out"]
    # two grids (the bed rules' constants, the scanning head's level), two halves each
    assert len(held) == 4 and sum(f.n for f in held if f.n) == 2 * 1464


def test_write_readme_rewrites_only_the_block(tmp_path, computed):
    figures, _ = computed
    text = README.read_text(encoding="utf-8")
    if BEGIN not in text:  # a README without the block yet: put an empty one at the end
        text += f"\n{BEGIN}\nold\n{END}\n"
    copy = tmp_path / "README.md"
    copy.write_text(replace_block(text, "stale\n"), encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(PACKAGE.parent)}
    cmd = [sys.executable, "-m", "nimscore.evidence", "--only", *README_GROUPS]
    cmd += ["--no-markdown", "--write-readme", str(copy), "--json", str(tmp_path / "e.json")]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    new = copy.read_text(encoding="utf-8")
    assert new == replace_block(text, readme_block(figures))
    assert new.split(BEGIN)[0] == text.split(BEGIN)[0] and new.split(END)[1] == text.split(END)[1]
    doc = json.loads((tmp_path / "e.json").read_text())
    assert [f["name"] for f in doc["figures"]] == [f.name for f in figures]
    assert doc["figures"][0]["count"] == figures[0].count() and "timings_s" in doc


def test_import_nimscore_does_not_load_evidence():
    code = "import sys, nimscore; print('nimscore.evidence' in sys.modules)"
    env = {**os.environ, "PYTHONPATH": str(PACKAGE.parent)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "False", out.stderr


def test_outside_a_checkout_it_says_so(tmp_path):
    # An installed copy: the package without the checkout's tests/ beside it.
    site = tmp_path / "site" / "lib" / "x"
    shutil.copytree(PACKAGE, site / "nimscore")
    env = {**os.environ, "PYTHONPATH": str(site)}
    res = subprocess.run(
        [sys.executable, "-m", "nimscore", "evidence", "--only", "cidco"],
        capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "need a source checkout" in res.stderr and "Traceback" not in res.stderr
    # The same installed copy, run from a checkout (as CI runs an installed wheel), or
    # pointed at one, finds it; pointed elsewhere, it says so.
    code = "from nimscore.evidence.figures import checkout_root; print(checkout_root())"
    for cwd, extra in ((ROOT / "docs", {}), (tmp_path, {"NIMSCORE_CHECKOUT": str(ROOT)})):
        res = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True,
            env={**env, **extra}, cwd=cwd, timeout=60,
        )  # fmt: skip
        assert res.returncode == 0 and Path(res.stdout.strip()) == ROOT.resolve(), res.stderr
    res = subprocess.run(
        [sys.executable, "-m", "nimscore", "evidence", "--only", "cidco"],
        capture_output=True, text=True, env={**env, "NIMSCORE_CHECKOUT": str(tmp_path)},
        cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2 and "need a source checkout" in res.stderr, res.stderr


def test_unknown_group_is_an_input_error():
    from nimscore.errors import InputError

    with pytest.raises(InputError, match="only"):
        compute(["nope"])
