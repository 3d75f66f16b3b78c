"""A publisher in a process of its own (the middleware delivers in-process messages without the
wire, where a bad payload does no harm): ``python raw_publisher.py TOPIC TYPE FIRST_HEX
THEN_HEX [COUNT [PERIOD]]`` waits for a subscriber, publishes the bytes ``FIRST_HEX`` once (e.g.
empty: ``''``), then ``THEN_HEX`` ``COUNT`` times (default 2), ``PERIOD`` seconds apart, then
stays until it is terminated (a writer that goes quiet, as one that sets a speed once)."""

from __future__ import annotations

import sys
import time


def main(argv: list[str]) -> int:
    import rclpy

    from dpf_control.ros.rosutil import message_class

    topic, msgtype, first, then = argv[1:5]
    count = int(argv[5]) if len(argv) > 5 else 2
    period = float(argv[6]) if len(argv) > 6 else 0.1
    rclpy.init()
    node = rclpy.create_node('raw_publisher')
    pub = node.create_publisher(message_class(msgtype), topic, 10)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)   # every reader of the topic matched
    try:
        pub.publish(bytes.fromhex(first))
        print('first sent', flush=True)
        for _ in range(count):
            time.sleep(period)
            pub.publish(bytes.fromhex(then))
        while rclpy.ok():
            time.sleep(0.05)
    except Exception:  # terminated: rclpy's signal handler shut the context down
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
