"""The CLI turns Python's cyclic garbage collector off while a one-bake command runs
(its imports and numba's compiles create objects by the hundred thousand; see
`bakecli.cli.main._collector_off`), leaves it on for `batch`, which runs many bakes in
one process, and gives a program that calls the CLI in-process its setting back."""

from __future__ import annotations

import gc

import click
import pytest

from bakecli.cli import main as cli_main


@pytest.fixture
def collector_restored():
    was = gc.isenabled()
    yield
    if was:
        gc.enable()
    else:
        gc.disable()


@pytest.mark.parametrize("command, paused", [("bake", True), ("info", True),
                                             ("check", True), ("batch", False)])
def test_collector_paused_except_for_batch(collector_restored, monkeypatch, command,
                                           paused):
    during = []
    gc.enable()
    # the collector's state while the command runs: read from inside click's context
    monkeypatch.setattr(click.Context, "exit", _recording_exit(during))
    assert cli_main._run([command, "--help"]) == 0
    assert during == [not paused]
    assert gc.isenabled(), "the caller's setting is given back"


def _recording_exit(during: list):
    original = click.Context.exit

    def exit_(self, code=0):
        if self.parent is not None:  # the subcommand's --help exits its own context
            during.append(gc.isenabled())
        return original(self, code)

    return exit_


def test_collector_setting_given_back(collector_restored):
    for before in (True, False):
        gc.enable() if before else gc.disable()
        with click.Context(cli_main.cli) as ctx:
            cli_main._collector_off(ctx)
            assert not gc.isenabled()
        assert gc.isenabled() is before
