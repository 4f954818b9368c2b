"""Tiny ROS 2 child-process probe for the discovery tests (not a test module).

    python ros_probe.py pub TOPIC          publish std_msgs/String at 50 Hz until SIGINT
    python ros_probe.py sub TOPIC N        print 'RECEIVED <n> <seconds>' after N messages,
                                           then 'GONE <seconds>' once no publisher is left
    python ros_probe.py streams NS         subscribe (reliable, keep_last 1000) to the six
                                           sample streams of a sim_node in NS ('' = /), as a
                                           lab's plotting tool would; 'COUNT <n>' (traction
                                           messages) on SIGINT

Every line goes to stdout, flushed.  Exits 0 on SIGINT or when done.
"""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import String


def say(*words):
    print(*words, flush=True)


def pub(node, topic):
    publisher = node.create_publisher(String, topic, 10)
    count = [0]

    def tick():
        count[0] += 1
        publisher.publish(String(data=str(count[0])))

    node.create_timer(0.02, tick)
    say("READY")
    rclpy.spin(node)


def sub(node, topic, wanted):
    received = []
    node.create_subscription(String, topic, received.append, 10)
    t0 = time.monotonic()
    say("READY")
    while len(received) < wanted:
        rclpy.spin_once(node, timeout_sec=0.05)
    say("RECEIVED", len(received), "%.3f" % (time.monotonic() - t0))
    t1 = time.monotonic()
    while node.count_publishers(topic) > 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    say("GONE", "%.3f" % (time.monotonic() - t1))


def streams(node, ns):
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64

    count = [0]

    def on_traction(msg):
        count[0] += 1

    for name in ("n_m", "n_c", "x_c", "y", "substrate_displacement"):
        node.create_subscription(Float64, ns + "/" + name, lambda msg: None, 1000)
    node.create_subscription(WrenchStamped, ns + "/traction", on_traction, 1000)
    say("READY")
    try:
        rclpy.spin(node)
    finally:
        say("COUNT", count[0])


def main(argv):
    rclpy.init()
    node = Node("mc_ros_probe_" + argv[1])
    try:
        if argv[1] == "pub":
            pub(node, argv[2])
        elif argv[1] == "streams":
            streams(node, argv[2] if len(argv) > 2 else "")
        else:
            sub(node, argv[2], int(argv[3]))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
