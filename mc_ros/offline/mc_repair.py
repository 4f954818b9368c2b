"""``mc_repair IN OUT``: rewrite a damaged bag into a valid one that every tool opens.

IN is a bag directory or a bare ``.mcap`` file, typically one cut short by a killed recorder
(no summary, no footer: mcap's seeking reader, rosbags and ``ros2 bag`` refuse it). OUT is the
new bag directory (it must not exist; ``OUT.mcap`` means the directory ``OUT``): ``metadata.yaml``
and ``OUT_0.mcap`` with chunks, summary and footer, the recovered messages unchanged, the
``mc_ros`` metadata record and the reset records. The report says what was recovered and what
was lost, as ``mcap recover`` does. The logic is :func:`mc_ros.bag.repair.repair_bag`; see
docs/recording.md. Also ``python -m mc_ros.offline.mc_repair``.

Exit status: 0 written (also when something was lost: the report says what), 2 bad input or
output (missing path, not an MCAP file, nothing recoverable, OUT exists, cannot write) with one
line on stderr, 130 after Ctrl-C (nothing written); an unexpected failure is a bug and shows
its traceback. No rclpy import.
"""

from __future__ import annotations

import argparse
import sys

from mc_ros.util.cli import console_main
from mc_ros.util.cli_types import OneLineParser

__all__ = ["main", "build_parser"]

PROG = "mc_repair"
EXIT_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog=PROG,
        description="Rewrite a truncated or damaged bag (directory or .mcap) into a valid bag "
        "directory (summary, footer, metadata.yaml, mc_ros record) that mcap, "
        "rosbags and ros2 bag open; report what was recovered and what was lost.",
        epilog="example: mc_repair sim_node_2025_01_31-12_00_00 sim_node_repaired",
    )
    ap.add_argument("input", metavar="IN", help="bag directory or .mcap file to repair")
    ap.add_argument("output", metavar="OUT", help="new bag directory to write (must not exist)")
    ap.add_argument(
        "--compression",
        choices=("zstd", "lz4", "none"),
        default="zstd",
        help="chunk compression of OUT (default zstd, as sim_node records)",
    )
    return ap


def _say(text: str, stream=None) -> None:
    print(f"{PROG}: {text}", file=stream or sys.stdout, flush=True)


@console_main(PROG, interrupted="interrupted; nothing written")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from mc_ros.bag.repair import output_directory, repair_bag
    from mc_ros.bag.writer import BagError

    out, note = output_directory(args.output)
    try:
        report = repair_bag(args.input, out, compression=args.compression)
    except OSError as exc:  # reading IN or writing OUT failed: one line naming the file
        raise BagError(f"{exc.filename or args.input}: {exc.strerror or exc}") from None
    if note:
        report.notes.insert(0, note)
    for line in report.lines():
        _say(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
