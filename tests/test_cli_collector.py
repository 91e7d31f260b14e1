"""The CLI turns Python's cyclic garbage collector off for one-bake commands (their
imports and numba's compiles create objects by the hundred thousand; see
`bakecli.cli.main._collector_off`) and leaves it on for `batch`, which runs many bakes
in one process."""

from __future__ import annotations

import gc

import pytest

from bakecli.cli import main as cli_main


@pytest.fixture
def collector_restored():
    was = gc.isenabled()
    gc.enable()
    yield
    if was:
        gc.enable()
    else:
        gc.disable()


@pytest.mark.parametrize("command, enabled", [("bake", False), ("info", False),
                                              ("check", False), ("batch", True)])
def test_collector_off_except_for_batch(collector_restored, command, enabled):
    assert cli_main._run([command, "--help"]) == 0
    assert gc.isenabled() is enabled
