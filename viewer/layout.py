"""The shipped Foxglove layout: ``deploy/foxglove/anicov-layout.json``.

A 3D panel on the ``world`` frame seen from above (``/scene``, ``/tf``, ``/detections``),
beside four panels: plots of H over time (``/swarm.cost``); of ``|p - C|`` (the swarm's
largest and robots 0 to :data:`PLOTTED_ROBOTS` - 1); of the control rates and of drops,
neighbours and alive robots; and the log of ``/events``. In the layout format Foxglove
exports and imports (*Layouts* > *Import from file...*); made here from the topic names of
:mod:`viewer.outlet`, so the two cannot drift apart::

    python -m viewer.layout deploy/foxglove/anicov-layout.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from viewer.outlet import (
    DETECTIONS_TOPIC,
    EVENTS_TOPIC,
    SCENE_TOPIC,
    SWARM_TOPIC,
    TF_TOPIC,
    robot_topic,
)

PLOTTED_ROBOTS = 4
"""Robots with their own series in the plots (add ``/robot/<id>.<field>`` for others)."""
SHIPPED = Path(__file__).resolve().parents[1] / "deploy" / "foxglove" / "anicov-layout.json"


def _series(path: str, label: str) -> dict:
    return {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}


def _plot(title: str, series: list[dict]) -> dict:
    return {
        "foxglovePanelTitle": title,
        "paths": series,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "isSynced": True,
        "xAxisVal": "timestamp",
    }


def _robots(field: str) -> list[dict]:
    return [_series(f"{robot_topic(r)}.{field}", f"robot {r}") for r in range(PLOTTED_ROBOTS)]


def layout() -> dict:
    """The layout as plain data."""
    three_d = {
        "foxglovePanelTitle": "swarm",
        "followMode": "follow-none",
        "followTf": "world",
        "cameraState": {
            "perspective": False,
            "distance": 12,
            "phi": 0.01,
            "thetaOffset": 0,
            "target": [0, 0, 0],
            "targetOffset": [2.5, 2, 0],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.01,
            "far": 5000,
        },
        "scene": {
            "enableStats": False,
            "backgroundColor": "#202830",
            "transforms": {"showLabel": False, "visible": False},
        },
        "topics": {
            SCENE_TOPIC: {"visible": True},
            TF_TOPIC: {"visible": True},
            DETECTIONS_TOPIC: {"visible": True, "type": "axis", "axisScale": 0.05},
        },
        "layers": {"grid": {"visible": False, "layerId": "foxglove.Grid"}},
    }
    configs = {
        "3D!anicov": three_d,
        "Plot!cost": _plot("coverage cost H", [_series(f"{SWARM_TOPIC}.cost", "H")]),
        "Plot!offset": _plot(
            "|p - C| [m]", [_series(f"{SWARM_TOPIC}.max_offset_m", "max"), *_robots("offset_m")]
        ),
        "Plot!rate": _plot(
            "control rate [Hz]", [_series(f"{SWARM_TOPIC}.min_rate_hz", "min"), *_robots("rate_hz")]
        ),
        "Plot!health": _plot(
            "drops, neighbours, alive",
            [
                _series(f"{SWARM_TOPIC}.drops", "drops"),
                _series(f"{SWARM_TOPIC}.mean_neighbours", "mean neighbours"),
                _series(f"{SWARM_TOPIC}.alive", "alive"),
            ],
        ),
        "RosOut!events": {
            "foxglovePanelTitle": "events",
            "searchTerms": [],
            "minLogLevel": 1,
            "topicToRender": EVENTS_TOPIC,
        },
    }
    plots = {
        "direction": "column",
        "splitPercentage": 50,
        "first": {"direction": "column", "first": "Plot!cost", "second": "Plot!offset"},
        "second": {"direction": "column", "first": "Plot!rate", "second": "Plot!health"},
    }
    return {
        "configById": configs,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "splitPercentage": 60,
            "first": "3D!anicov",
            "second": {
                "direction": "column",
                "splitPercentage": 72,
                "first": plots,
                "second": "RosOut!events",
            },
        },
    }


def layout_text() -> str:
    """The layout file's text (JSON, two-space indents, final newline)."""
    return json.dumps(layout(), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write the layout to the path given (default: the shipped file)."""
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else SHIPPED
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(layout_text(), encoding="utf-8")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
