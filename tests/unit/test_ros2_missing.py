"""Without the ros2 extra, a scenario on the rclpy transport is refused in one line."""

from __future__ import annotations

import argparse

from deploy import launcher


def test_a_run_on_rclpy_without_rclpy_says_what_to_install_and_exits_2(
    monkeypatch, tmp_path, capsys
):
    monkeypatch.setattr(launcher, "rclpy_available", lambda: False)
    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    args = parser.parse_args(["ros2-6.2", "--out", str(tmp_path / "run")])
    assert launcher.run(args) == launcher.EXIT_BAD_INPUT
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert "pip install 'anicov[ros2]'" in lines[0] and "rmw_zenoh" in lines[0]
    assert not (tmp_path / "run").exists()  # nothing started


def test_a_process_whose_transport_is_missing_exits_2_in_one_line(caplog):
    import logging

    from anicov.ros2.transport import RCLPY_MISSING, Ros2Unavailable
    from anicov.runtime import run_node
    from anicov.wire.session import add_zenoh_arguments

    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    parser.add_argument("--log-level", default="INFO")
    args = parser.parse_args(["--mode", "client", "--connect", "tcp/127.0.0.1:9"])

    def node_main(config, zenoh_config, stop):
        raise Ros2Unavailable(RCLPY_MISSING)

    log = logging.getLogger("probe")
    with caplog.at_level(logging.ERROR, logger="probe"):
        assert run_node(args, lambda: object(), node_main, log) == 2
    assert [r.getMessage() for r in caplog.records if r.name == "probe"] == [RCLPY_MISSING]
