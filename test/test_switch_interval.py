"""A node process's interpreter switch interval (`feature_localizer.nodes.switch_interval`)."""

from __future__ import annotations

import signal
import sys
from types import SimpleNamespace

import pytest

from feature_localizer.nodes import executables
from feature_localizer.nodes.switch_interval import NODE_SWITCH_INTERVAL_S


@pytest.fixture
def interpreter_settings():
    """Put back the switch interval and the signal handlers a node's start changes."""
    interval = sys.getswitchinterval()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM,
                                                       signal.SIGHUP)}
    yield
    sys.setswitchinterval(interval)
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def test_a_node_runs_with_the_short_switch_interval(interpreter_settings, monkeypatch):
    sys.setswitchinterval(0.005)  # Python's default
    seen = []

    def node_module(name):
        return SimpleNamespace(main=lambda: seen.append((name, sys.getswitchinterval())) or 0)

    monkeypatch.setattr(executables.importlib, 'import_module', node_module)
    assert executables.run('bag_replay_node') == 0
    assert seen == [('feature_localizer.nodes.bag_replay_node',
                     pytest.approx(NODE_SWITCH_INTERVAL_S))]
