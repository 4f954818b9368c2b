"""mc_replay: play a recorded session (rosbag2 MCAP bag) back onto ROS 2 topics.

    mc_replay PATH [--rate R] [--loop] [--start-offset S] [--topics T [T ...]]
              [--remap FROM:=TO ...] [--qos-profile-overrides-path FILE] [--delay S]
              [--wait-for-subscribers N] [--clock [HZ]] [--progress-period S] [--quiet]
              [--foxglove [PORT]] [--disable-keyboard-controls] [--start-paused]
              [--ros-args ...]

Also ``python -m mc_ros.ros.replay`` and ``ros2 run mc_ros
mc_replay``. PATH is a bag directory or a bare ``.mcap`` (ours, or any ROS 2 MCAP whose message
types are installed). Every recorded topic
is published with its recorded type and its original CDR bytes (never decoded), message i at
``start + (log_time_i - log_time_first) / rate`` on the steady clock, in log-time order (ties in
channel order). Parameter events (``/parameter_events``) are a topic like the others, so a
replayed session carries its parameter changes at the recorded times.

QoS: as recorded (the channel's ``offered_qos_profiles``, adapted like ``ros2 bag play`` when a
topic had several publishers), except that reliable volatile topics get ``keep_all`` history so a
lagging reliable subscriber makes publishing block (and the player says so) instead of losing
messages; ``--qos-profile-overrides-path`` overrides per topic. See docs/replay.md.

Controls (:mod:`mc_ros.ros.replay.controls`): on a terminal the keyboard pauses, steps and
changes the rate; ``--foxglove`` serves the bag to the Foxglove app with its timeline's
playback control (docs/foxglove.md).

Exit status: 0 when played (also after SIGTERM, or from a truncated file whose recoverable part
was played), 130 after Ctrl-C (once the clean stop is done), 2 for bad arguments or when
nothing can be played (not a bag, no message, no installed type, empty selection, a
``--foxglove`` port that cannot be served), 1 for an
unexpected ROS failure.
"""

from __future__ import annotations

import argparse
import os
import sys

from mc_ros.ros.replay.controls import make_controls
from mc_ros.ros.replay.plan import CLOCK_TOPIC, build_plan, load_qos_overrides, parse_remaps
from mc_ros.ros.replay.player import PROG, Player, say
from mc_ros.util.cli import EXIT_INTERRUPTED, console_main
from mc_ros.util.cli_types import OneLineParser, count, non_negative, positive
from mc_ros.util.errors import McRosError

__all__ = ["main", "make_parser", "DEFAULT_CLOCK_HZ", "DEFAULT_FOXGLOVE_PORT"]

DEFAULT_CLOCK_HZ = 40.0
#: ``--foxglove`` without a port.
DEFAULT_FOXGLOVE_PORT = 8765


def _port(text: str) -> int:
    """A TCP port, 0 to 65535 (0: any free port)."""
    port = count("PORT")(text)
    if port > 65535:
        raise argparse.ArgumentTypeError(f"PORT must be <= 65535, got {port}")
    return port


def make_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog=PROG,
        description="Play a recorded session (rosbag2 MCAP bag directory or .mcap file) back "
        "onto ROS 2 topics: recorded types, original bytes, recorded timing and "
        "QoS. See docs/replay.md.",
        epilog="ROS arguments go after --ros-args (e.g. --ros-args -r __node:=player). "
        "Put PATH first when using --topics or --remap with several values. "
        "Exit status 2: bad arguments or nothing to play.",
    )
    ap.add_argument("path", nargs="?", metavar="PATH", help="bag directory or .mcap file")
    ap.add_argument(
        "-r",
        "--rate",
        type=positive(),
        default=1.0,
        help="playback speed factor (any positive number; default 1)",
    )
    ap.add_argument("-l", "--loop", action="store_true", help="play the bag over and over")
    ap.add_argument(
        "--start-offset",
        type=non_negative(),
        default=0.0,
        metavar="S",
        help="start S seconds (recorded time) after the first message",
    )
    ap.add_argument(
        "--topics",
        nargs="+",
        action="extend",
        metavar="TOPIC",
        help="play only these topics (recorded names)",
    )
    ap.add_argument(
        "-m",
        "--remap",
        nargs="+",
        action="extend",
        default=[],
        metavar="FROM:=TO",
        help="publish recorded topic FROM on TO",
    )
    ap.add_argument(
        "--qos-profile-overrides-path",
        metavar="FILE",
        help="YAML: topic -> {reliability, durability, history, depth, deadline, "
        "lifespan}, as for ros2 bag play",
    )
    ap.add_argument(
        "-d",
        "--delay",
        type=non_negative(),
        default=0.0,
        metavar="S",
        help="wait S seconds (wall time) before the first message",
    )
    ap.add_argument(
        "--wait-for-subscribers",
        type=count(),
        default=0,
        metavar="N",
        help="before playing, wait until N subscriber nodes are on the played "
        "topics and all their subscriptions are matched",
    )
    ap.add_argument(
        "--clock",
        type=positive(),
        nargs="?",
        const=DEFAULT_CLOCK_HZ,
        default=None,
        metavar="HZ",
        help="publish /clock with the recorded time at HZ "
        f"(default {DEFAULT_CLOCK_HZ:g}) of wall time",
    )
    ap.add_argument(
        "--progress-period",
        type=non_negative(),
        default=None,
        metavar="S",
        help="progress line every S seconds (default 0.25 on a terminal, 5 "
        "otherwise; 0: only the final line)",
    )
    ap.add_argument("-q", "--quiet", action="store_true", help="do not list the topics")
    # -- playback controls (mc_ros.ros.replay.controls) --
    ap.add_argument(
        "--foxglove",
        type=_port,
        nargs="?",
        const=DEFAULT_FOXGLOVE_PORT,
        default=None,
        metavar="PORT",
        help="serve the bag to Foxglove on ws://127.0.0.1:PORT (default "
        f"{DEFAULT_FOXGLOVE_PORT}) with playback control from its timeline; the player "
        "then waits at the end until Ctrl-C",
    )
    ap.add_argument(
        "--disable-keyboard-controls",
        action="store_true",
        help="no keyboard controls (on a terminal: space pause/resume, right arrow next "
        "message while paused, up/down rate +/- 0.1)",
    )
    ap.add_argument("--start-paused", action="store_true", help="start paused")
    return ap


#: Options whose value may be left out: a following token that is not such a number (the
#: bag's path, ``--clock BAG``, ``--foxglove BAG``) is not taken as their value.
_OPTIONAL_VALUES: dict[str, tuple[type, float]] = {
    "--clock": (float, DEFAULT_CLOCK_HZ),
    "--foxglove": (int, DEFAULT_FOXGLOVE_PORT),
}


def _split_argv(argv: list[str]) -> tuple[list[str], list[str]]:
    """(our arguments, argv for rclpy.init) -- ROS arguments follow --ros-args."""
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        ours, ros = argv[1:i], argv[:1] + argv[i:]
    else:
        ours, ros = argv[1:], argv[:1]
    out = []
    for j, tok in enumerate(ours):  # `--clock PATH` means --clock at the default rate
        out.append(tok)
        if tok in _OPTIONAL_VALUES and j + 1 < len(ours):
            number, default = _OPTIONAL_VALUES[tok]
            try:
                number(ours[j + 1])
            except ValueError:
                out[-1] = f"{tok}={default:g}"
    return out, ros


def _find_path(ns: argparse.Namespace, ap: argparse.ArgumentParser) -> None:
    if ns.path is not None:
        return
    for attr in ("topics", "remap"):
        values = getattr(ns, attr) or []
        if values and ":=" not in values[-1] and os.path.exists(values[-1]):
            ns.path = values.pop()
            return
    ap.error("the following arguments are required: PATH")


@console_main(PROG)
def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else [PROG] + list(args)
    ours, ros_argv = _split_argv(list(argv))
    ap = make_parser()
    ns = ap.parse_args(ours)
    _find_path(ns, ap)
    remaps = parse_remaps(ns.remap)
    overrides = load_qos_overrides(ns.qos_profile_overrides_path)
    exclude = [CLOCK_TOPIC] if ns.clock and CLOCK_TOPIC not in remaps else []
    plan = build_plan(
        ns.path,
        topics=ns.topics,
        remaps=remaps,
        start_offset=ns.start_offset,
        qos_overrides=overrides,
        exclude=exclude,
    )
    for w in plan.warnings:
        say(f"warning: {w}")
    rec = plan.recovery
    if rec is not None and not rec.complete:
        say(
            f"playing what could be recovered: {rec.messages} messages; "
            f"{rec.bytes_lost} bytes at the end of the file are lost"
        )
    controls = make_controls(ns)
    if controls is not None:  # a --foxglove port that cannot be served: before ROS starts
        controls.serve(plan)
    player = Player(plan, ns, ros_argv, controls=controls)
    try:
        return player.run()
    except KeyboardInterrupt:  # a second Ctrl-C: given up at once
        say("interrupted")
        return EXIT_INTERRUPTED
    except McRosError:  # bad input found while starting (ROS arguments): one line, status 2
        raise
    except Exception as exc:  # noqa: BLE001 - one line, not a traceback, for ROS failures
        if os.environ.get("MC_REPLAY_DEBUG"):
            raise
        say(f"error: {type(exc).__name__}: {exc}".replace("\n", " "))
        return 1
    finally:
        if controls is not None:
            controls.close()
