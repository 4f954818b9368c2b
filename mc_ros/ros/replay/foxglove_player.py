"""``mc_replay BAG --foxglove [PORT]``: the bag served to Foxglove, steered from its timeline.

The played topics become Foxglove channels (their recorded types as ``ros2msg`` schemas, the
recorded CDR bytes, each message at its recorded log time), with the bag's time range and
playback control: play, pause, seek and speed from Foxglove's timeline act on the same
:class:`~mc_ros.ros.replay.controls.Transport` as the keyboard, so DDS and Foxglove see the
same playback. The current position is broadcast as the server time (the timeline's cursor).
"""

from __future__ import annotations

from typing import Any

from mc_ros.bag.foxglove import DEFAULT_ADDRESS, FoxgloveServer, PlaybackReply

__all__ = ["FoxglovePlayback"]


class FoxglovePlayback:
    """The Foxglove server of a playback (a ``PlaybackSource`` for its timeline)."""

    def __init__(self, plan: Any, controls: Any, port: int, address: str = DEFAULT_ADDRESS):
        self.plan = plan
        self.controls = controls
        channels: dict[str, str] = {}
        for tr in plan.tracks:
            channels.setdefault(tr.out_name, tr.msgtype)
        self._topic_of = [tr.out_name for tr in plan.tracks]
        self.server = FoxgloveServer(
            channels,
            name=f"mc_replay {plan.path}",
            address=address,
            port=port,
            playback=self,
            time_range=(int(plan.t_start_ns), int(plan.t_end_ns)),
        )
        self.url = self.server.url

    def log(self, i: int, data: bytes) -> None:
        """Message ``i`` of the plan, as it is published."""
        p = self.plan
        self.server.log(self._topic_of[int(p.track_of[i])], bytes(data), int(p.log_times[i]))

    def broadcast_time(self, recorded_ns: int) -> None:
        self.server.broadcast_time(recorded_ns)

    def _reply(self, did_seek: bool) -> PlaybackReply:
        c = self.controls
        tr = c.transport
        status = "ended" if c.ended else ("paused" if tr.paused else "playing")
        return PlaybackReply(status, int(c.position_ns), float(tr.rate), did_seek)

    def state_changed(self, did_seek: bool) -> None:
        """A change not asked for by a Foxglove client (a key, the end of the bag)."""
        self.server.broadcast_playback(self._reply(did_seek))

    def playback_request(self, play: bool, speed: float, seek_ns: int | None) -> PlaybackReply:
        tr = self.controls.transport
        if speed > 0 and speed != tr.rate:
            tr.set_rate(speed)
        if seek_ns is not None:
            tr.seek(seek_ns)
            self.controls.position_ns = int(
                min(max(seek_ns, self.plan.t_start_ns), self.plan.t_end_ns)
            )
            self.controls.ended = False
        tr.set_paused(not play)
        return self._reply(seek_ns is not None)

    def close(self) -> None:
        self.server.close()
