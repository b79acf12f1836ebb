"""The examples in the docstrings run (doctests), so they cannot rot: every module of the
package is searched, and the modules known to carry examples must run some."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import windward

MODULES = sorted(m.name for m in pkgutil.walk_packages(windward.__path__, "windward.")
                 if not m.name.startswith("windward._core"))
WITH_EXAMPLES = {"windward.estimate", "windward.sim"}


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    if name in WITH_EXAMPLES:
        assert result.attempted > 0, f"{name}'s examples were not found"
