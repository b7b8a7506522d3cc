"""`ucm --help` of each sub-command says what every option does (and its default), and
``ucm replay`` offers what ``python -m ucm_bringup.replay`` offers."""

from __future__ import annotations

import argparse

import pytest

from ucm_bringup import cli


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize('name', sorted(_subcommands()))
def test_every_option_has_help(name):
    sub = _subcommands()[name]
    bare = [a.option_strings for a in sub._actions if a.option_strings and not a.help]
    assert not bare, f'ucm {name}: options without help: {bare}'


def test_mode_help_names_the_default():
    mode = next(a for a in _subcommands()['run']._actions if '--mode' in a.option_strings)
    assert 'default: lockstep' in mode.help


def test_replay_offers_the_replay_module_s_options():
    options = set(_subcommands()['replay']._option_string_actions)
    assert {'--rate', '--topics', '--wait-for-subscribers'} <= options
