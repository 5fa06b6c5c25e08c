"""Drop counting, session config and the process runtime helpers."""

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import threading

import pytest

from anicov.runtime import Ticker, stop_on_signals
from anicov.wire import Command, DropCounter, Event
from anicov.wire.drops import HANDLER_ERROR, HANDLER_ERROR_LOG
from anicov.wire.session import add_zenoh_arguments, config_from_args, make_config, router_config


def test_drop_counter_counts_and_logs_once_per_kind(caplog):
    drops = DropCounter(logging.getLogger("test.drops"))
    with caplog.at_level(logging.WARNING, logger="test.drops"):
        for _ in range(3):
            assert drops.decode(Command, b"\xc1", "anicov/s/cmd/1") is None
        assert drops.decode(Command, Event(stamp_s=0.0, name="x").encode(), "k") is None
        drops.drop("unknown_robot", "robot 99")
    assert drops.snapshot() == {"not_msgpack": 3, "wrong_kind": 1, "unknown_robot": 1}
    assert drops.total == 5
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 3
    assert "anicov/s/cmd/1" in warnings[0] and "not_msgpack" in warnings[0]


def test_drop_counter_passes_good_messages_and_is_thread_safe():
    drops = DropCounter(logging.getLogger("test.drops"))
    event = Event(stamp_s=1.0, name="kill", robot=2)
    assert drops.decode(Event, event.encode(), "k").robot == 2
    threads = [
        threading.Thread(target=lambda: [drops.drop("x", "") for _ in range(1000)])
        for _ in range(4)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert drops.snapshot() == {"x": 4000}


@pytest.mark.handler_errors_expected
def test_a_bug_in_a_guarded_handler_is_logged_with_its_traceback_rate_limited(caplog):
    now = [0.0]
    drops = DropCounter(logging.getLogger("test.drops"), clock=lambda: now[0])

    def buggy(sample):
        raise KeyError(sample)

    safe = drops.guarded(buggy)
    with caplog.at_level(logging.ERROR, logger="test.drops"):
        for t in (0.0, 0.3, 0.6, 1.0, 1.2, 2.5):
            now[0] = t
            safe(t)  # never raises
    assert drops.snapshot() == {HANDLER_ERROR: 6}
    logged = [r for r in caplog.records if r.getMessage().startswith(HANDLER_ERROR_LOG)]
    # At 0.0, then 1.0 (two untold since), then 2.5 (one untold: 1.2).
    assert [
        r.getMessage().endswith(tail)
        for r, tail in zip(
            logged,
            ("buggy", "(2 more since the last traceback)", "(1 more since the last traceback)"),
            strict=True,
        )
    ] == [True, True, True]
    assert all(r.exc_info and r.exc_info[0] is KeyError for r in logged)


def _parse(*argv):
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return parser.parse_args(argv)


def test_flags_and_config():
    args = _parse(
        "--mode",
        "client",
        "--connect",
        "tcp/127.0.0.1:7447",
        "--connect",
        "tcp/127.0.0.1:7448",
        "--swarm",
        "run-3",
    )
    assert args.swarm == "run-3" and args.listen == [] and args.config is None
    config = config_from_args(args)
    assert json.loads(config.get_json("mode")) == "client"
    assert json.loads(config.get_json("connect/endpoints")) == [
        "tcp/127.0.0.1:7447",
        "tcp/127.0.0.1:7448",
    ]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert _parse().swarm == "default"


def test_bad_flags_are_refused(capsys):
    for argv in (["--swarm", "a/b"], ["--mode", "broker"]):
        with pytest.raises(SystemExit):
            _parse(*argv)
    assert "swarm" in capsys.readouterr().err
    with pytest.raises(ValueError, match="connect"):
        make_config("client")
    with pytest.raises(ValueError, match="listen"):
        router_config([])


def test_config_file_is_loaded_and_flags_override(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text(
        '{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:7000"] },'
        " scouting: { multicast: { enabled: true } } }"
    )
    config = make_config("peer", listen=["tcp/127.0.0.1:7001"], config_file=path)
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    router = router_config(["tcp/127.0.0.1:7002"])
    assert json.loads(router.get_json("mode")) == "router"


class _FakeClock:
    def __init__(self):
        self.now_s = 100.0

    def __call__(self):
        return self.now_s


class _AdvancingStop:
    """A stop event whose wait() advances the fake clock instead of blocking."""

    def __init__(self, clock):
        self.clock, self.waits = clock, []

    def wait(self, timeout_s):
        self.waits.append(round(timeout_s, 9))
        self.clock.now_s += timeout_s
        return False


def test_ticker_keeps_a_drift_free_schedule():
    clock = _FakeClock()
    ticker = Ticker(0.01, clock=clock)
    stop = _AdvancingStop(clock)
    assert ticker.wait(stop)
    clock.now_s += 0.004  # work took 4 ms: the next wait is shortened, not shifted
    assert ticker.wait(stop)
    assert stop.waits == [0.01, 0.006]
    clock.now_s += 0.015  # late by 5 ms: due at once, the schedule is kept
    ticker.wait(stop)
    assert stop.waits[-1] == 0.0 and abs(clock.now_s - 100.035) < 1e-9
    ticker.wait(stop)
    assert abs(clock.now_s - 100.04) < 1e-9 and ticker.late_ticks == 0


def test_ticker_resets_after_a_stall_instead_of_bursting():
    clock = _FakeClock()
    ticker = Ticker(0.01, max_lag_ticks=5, clock=clock)
    stop = _AdvancingStop(clock)
    ticker.wait(stop)
    clock.now_s += 1.0  # a one-second stall
    ticker.wait(stop)
    assert ticker.late_ticks >= 90
    start_s = clock.now_s
    ticker.wait(stop)
    assert 0.0 < clock.now_s - start_s <= 0.01 + 1e-9


def test_ticker_returns_false_once_stopped():
    stop = threading.Event()
    stop.set()
    assert not Ticker(10.0).wait(stop)
    with pytest.raises(ValueError, match="period_s"):
        Ticker(0.0)


def test_stop_on_signals_sets_the_event_and_restores_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        assert not stop.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(5.0)
    assert signal.getsignal(signal.SIGTERM) is before


STOP_WHILE_WAITING = """
import os, signal
from anicov.runtime import stop_on_signals
with stop_on_signals() as stop:
    with stop._cond:  # the event's lock, as Event.wait holds it around its wait
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs here, between two bytecodes
        for _ in range(10000):
            pass
    print("stopped" if stop.wait(5.0) else "not set")
"""


def test_a_signal_while_the_main_thread_holds_the_events_lock_still_stops():
    """A handler calling ``stop.set()`` itself deadlocked here: agents that ignored SIGINT
    and SIGTERM at the end of a run and had to be SIGKILLed."""
    result = subprocess.run(
        [sys.executable, "-c", STOP_WHILE_WAITING], capture_output=True, text=True, timeout=60
    )
    assert (result.returncode, result.stdout.strip()) == (0, "stopped"), result.stderr
