"""The examples in the public docstrings run (doctests), so they cannot rot."""

from __future__ import annotations

import doctest

import pytest

import windward.config
import windward.log
import windward.sim


@pytest.mark.parametrize("module", [windward.sim, windward.config, windward.log])
def test_docstring_examples_run(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
