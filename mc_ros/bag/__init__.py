"""rosbag2-compatible MCAP recording and reading, without rclpy.

* :class:`SessionRecorder` records a session as sim_node does (streams, stamps,
  ``/parameter_events``, resets, the ``mc_ros`` record); :func:`write_samples` writes a
  simulator's samples that way in one call.
* :class:`BagWriter` writes a bag directory (``metadata.yaml`` + ``NAME_0.mcap``) laid out as
  ``ros2 bag record -s mcap`` writes it, from CDR bytes; :func:`mc_ros_metadata` builds the
  ``mc_ros`` record (parameters at the start, as JSON).
* :mod:`mc_ros.bag.cdr` encodes/decodes the streamed message types without ROS;
  :mod:`mc_ros.bag.parameter_events` the ``ParameterEvent`` messages.
* :func:`read_bag` reads a bag (or a bare ``.mcap``, also truncated ones) into numpy arrays;
  :func:`repair_bag` rewrites a truncated one into a valid bag (``mc_repair``).

See docs/recording.md for the layout and the API.
"""

from typing import TYPE_CHECKING

from mc_ros.util.lazy import lazy_exports

#: name -> the submodule that defines it, imported on first use (PEP 562): yaml, the
#: reader and the writer load only when used.
_EXPORTS: dict[str, str] = {
    "message_definition": "msgdefs",
    "qos_profile_dict": "msgdefs",
    "qos_profiles_yaml": "msgdefs",
    "type_description_hash": "msgdefs",
    "parameter_event_cdr": "parameter_events",
    "Bag": "reader",
    "ParameterChange": "reader",
    "Recovery": "reader",
    "Reset": "reader",
    "TopicData": "reader",
    "read_bag": "reader",
    "SessionRecorder": "recorder",
    "StreamBatch": "recorder",
    "StreamEncoder": "recorder",
    "write_samples": "recorder",
    "RepairReport": "repair",
    "repair_bag": "repair",
    "FLOAT64_TOPICS": "streams",
    "SAMPLE_TOPICS": "streams",
    "TRACTION_TOPIC": "streams",
    "resolve_topic": "streams",
    "sample_stamps": "streams",
    "stream_qos": "streams",
    "RESET_METADATA": "writer",
    "BagError": "writer",
    "BagWriter": "writer",
    "RecordingError": "writer",
    "mc_ros_metadata": "writer",
}

if TYPE_CHECKING:
    from mc_ros.bag import cdr
    from mc_ros.bag.msgdefs import (
        message_definition,
        qos_profile_dict,
        qos_profiles_yaml,
        type_description_hash,
    )
    from mc_ros.bag.parameter_events import parameter_event_cdr
    from mc_ros.bag.reader import Bag, ParameterChange, Recovery, Reset, TopicData, read_bag
    from mc_ros.bag.recorder import SessionRecorder, StreamBatch, StreamEncoder, write_samples
    from mc_ros.bag.repair import RepairReport, repair_bag
    from mc_ros.bag.streams import (
        FLOAT64_TOPICS,
        SAMPLE_TOPICS,
        TRACTION_TOPIC,
        resolve_topic,
        sample_stamps,
        stream_qos,
    )
    from mc_ros.bag.writer import (
        RESET_METADATA,
        BagError,
        BagWriter,
        RecordingError,
        mc_ros_metadata,
    )

__all__ = [  # alphabetical
    "Bag",
    "BagError",
    "BagWriter",
    "cdr",
    "FLOAT64_TOPICS",
    "mc_ros_metadata",
    "message_definition",
    "parameter_event_cdr",
    "ParameterChange",
    "qos_profile_dict",
    "qos_profiles_yaml",
    "read_bag",
    "RecordingError",
    "Recovery",
    "repair_bag",
    "RepairReport",
    "Reset",
    "RESET_METADATA",
    "resolve_topic",
    "sample_stamps",
    "SAMPLE_TOPICS",
    "SessionRecorder",
    "stream_qos",
    "StreamBatch",
    "StreamEncoder",
    "TopicData",
    "TRACTION_TOPIC",
    "type_description_hash",
    "write_samples",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
