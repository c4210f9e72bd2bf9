"""The docstring examples of the batch API, the batched backend and fma are tests (they must stay true)."""

import doctest

import pytest

from tbi_env.physics import batch, batched, fma


@pytest.mark.parametrize("module", [batch, batched, fma], ids=lambda m: m.__name__)
def test_docstring_examples_hold(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
