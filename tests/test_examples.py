"""Every docstring example of the package runs in the suite, and none is skipped.

The examples themselves are collected by pytest's ``--doctest-modules`` (see
``[tool.pytest.ini_options]`` in pyproject.toml: ``nimscore`` is a test path,
taken with ``--pyargs`` as the installed package). These tests make sure that
stays so: the option is on, no example hides behind ``+SKIP``, and the modules
that document themselves by example keep doing so.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import nimscore

#: Modules whose Examples sections are their main documentation: each must hold
#: at least one example (pytest runs them; this checks they did not vanish).
DOCUMENTED = [
    "nimscore.errors",
    "nimscore.validate",
    "nimscore.echo",
    "nimscore.sound",
    "nimscore.io.sonar852",
    "nimscore.io.xarray852",
    "nimscore.devices.base",
    "nimscore.devices.sonar852.driver",
    "nimscore.devices.bluesentry.driver",
    "nimscore.devices.bluesentry.protocol",
    "nimscore.devices.relay.protocol",
    "nimscore.devices.relay.driver",
    "nimscore.devices.nims.controller",
    "nimscore.localization.codes",
    "nimscore.localization.layout",
    "nimscore.localization.hall",
    "nimscore.localization.calibrate",
    "nimscore.cli.relay",
    "nimscore.sim.relay",
    "nimscore.sim.bluesentry",
    "nimscore.sim.nims",
    "nimscore.sim.cable",
    "nimscore.sim.world.frame",
    "nimscore.sim.motion",
]


def test_doctest_modules_is_on_for_the_installed_package(pytestconfig: pytest.Config) -> None:
    opts = pytestconfig.getini("addopts")
    assert "--doctest-modules" in opts and "--pyargs" in opts
    assert "nimscore" in pytestconfig.getini("testpaths")


def test_no_example_is_skipped() -> None:
    package = Path(nimscore.__file__).parent
    skipped = [
        f"{p.relative_to(package)}:{n}"
        for p in sorted(package.rglob("*.py"))
        for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if re.search(r"doctest:.*\+SKIP", line)
    ]
    assert not skipped, f"examples that never run: {skipped}"


def _all_modules() -> list[str]:
    names = ["nimscore"]
    for info in pkgutil.walk_packages(nimscore.__path__, "nimscore."):
        if not info.name.endswith("__main__"):
            names.append(info.name)
    return names


@pytest.mark.parametrize("name", DOCUMENTED)
def test_documented_modules_keep_their_examples(name: str) -> None:
    module = importlib.import_module(name)
    tests = doctest.DocTestFinder().find(module)
    assert sum(len(t.examples) for t in tests) > 0, f"{name} lost its examples"


def test_the_list_names_real_modules() -> None:
    assert set(DOCUMENTED) <= set(_all_modules())
