"""The Foxglove layout of a sim_node session, built from the stream conventions.

    python -m mc_ros.bag.foxglove_layout [OUT.json] [--namespace /fa1]

writes ``config/foxglove/mc_ros_layout.json`` (by default) with the SDK's layouts module
(``foxglove.layouts``): plots of traction, n_m / n_c and x_c / y (message paths from
:mod:`mc_ros.bag.streams`, so the layout follows the topic names), the Parameters panel, a
service-call button for ``~/reset`` and the /diagnostics summary. Import it once in the
Foxglove app (Layouts, Import from file) and open a connection to ``ws://localhost:8765``.
``test/test_foxglove_layout.py`` checks that the committed file is this module's output.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from mc_ros.bag.streams import NODE_NAME, TRACTION_TOPIC, node_name, resolve_topic

__all__ = ["layout", "layout_json", "DEFAULT_PATH", "main"]

#: Where the layout is kept in the source tree.
DEFAULT_PATH = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "mc_ros_layout.json"


def _plot(title: str, series: list[tuple[str, str]], y_label: str) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label) for path, label in series],
            y_axis_label=y_label,
            show_legend=True,
        ),
    )


def layout(namespace: str = "/") -> fl.Layout:
    """The layout for a sim_node in ``namespace`` (topics and services resolved there)."""

    def topic(name: str) -> str:
        return resolve_topic(namespace, name)

    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                content=_plot(
                    "traction [N]", [(f"{topic(TRACTION_TOPIC)}.wrench.force.x", "traction")], "N"
                )
            ),
            fl.SplitItem(
                content=_plot(
                    "attached motors n_m and clutches n_c",
                    [(f"{topic('n_m')}.data", "n_m"), (f"{topic('n_c')}.data", "n_c")],
                    "count",
                )
            ),
            fl.SplitItem(
                content=_plot(
                    "mean extensions x_c (clutches) and y (motors) [m]",
                    [(f"{topic('x_c')}.data", "x_c"), (f"{topic('y')}.data", "y")],
                    "m",
                )
            ),
        ],
    )
    side = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(proportion=3, content=fl.ParametersPanel(title="sim_node parameters")),
            fl.SplitItem(
                proportion=1,
                content=fl.ServiceCallPanel(
                    title="reset",
                    config=fl.ServiceCallConfig(
                        service_name=f"{node_name(namespace, NODE_NAME)}/reset",
                        request_payload="{}",
                        button_text="reset the simulation",
                        button_tooltip="~/reset (std_srvs/srv/Trigger): restart at t = 0 "
                        "with the current parameters and seed",
                    ),
                ),
            ),
            fl.SplitItem(
                proportion=2,
                content=fl.DiagnosticsSummaryPanel(
                    title="/diagnostics",
                    config=fl.DiagnosticsSummaryConfig(topic_to_render="/diagnostics"),
                ),
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=2, content=plots), fl.SplitItem(content=side)],
        )
    )


def layout_json(namespace: str = "/") -> str:
    """The layout as the committed file holds it (indented JSON, a final newline)."""
    return json.dumps(json.loads(layout(namespace).to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mc_ros.bag.foxglove_layout",
        description="Write the Foxglove layout of a sim_node session.",
    )
    ap.add_argument("out", nargs="?", default=str(DEFAULT_PATH), help="output JSON file")
    ap.add_argument("--namespace", default="/", help="the node's namespace (default /)")
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(layout_json(ns.namespace))
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
