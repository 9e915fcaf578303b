"""The loop's own subscription, taken on the runner's main thread instead of by an executor.

A lockstep run is a strict ping-pong (sample k -> controller -> command k -> plant), so every
microsecond between "the message is in the reader's history" and "the callback runs" is paid
twice per step.  Waiting on an rcl wait set that holds only the loop subscription and taking
the message directly skips the executor's dispatch: a bare ping-pong of our message types
(two processes on one CPU, 6 interleaved runs each on the CI VM) ran at 5.2-6.8k steps/s
through the EventsExecutor and 5.4-7.5k with the direct take (executor thread beside it).  In
plant_node + controller_node the gain is a few per cent, inside the VM's noise
(docs/realtime.md).

So a node asks for its one loop subscription with :func:`loop_subscription`; it is an ordinary
rcl subscription of that node (same topic, remapping, QoS; ``ros2 topic info`` lists it), but
it is not registered with the node's executor.  :func:`ehs_ros.runner.run` waits on it on the
main thread and calls the callback under ``node.loop_lock``, while the executor serves
everything else (timers, services, parameters, the other subscriptions) on a second thread;
the node's slow callbacks that touch the loop's state take the same lock.

A loop subscription may be ``raw``: its callback gets the CDR bytes of each message, which the
node decodes with :mod:`ehs_ros.wire` (no rclpy message object is built: the take costs a few
microseconds instead of tens; docs/realtime.md).

``EHS_LOOP_TAKE=executor`` creates a normal executor subscription instead (for comparison, or
should a future rclpy change the private wait-set API this relies on).
"""
from __future__ import annotations

import os
import time

from rclpy.type_support import check_is_valid_msg_type

from ehs_core.params import ConfigError

from .rclpy_compat import raw_subscription, wait_set


def direct_take_enabled() -> bool:
    mode = os.environ.get("EHS_LOOP_TAKE", "direct")
    if mode not in ("direct", "executor"):
        raise ConfigError("EHS_LOOP_TAKE", f"environment variable is {mode!r}; valid: direct, executor")
    return mode == "direct"


class LoopSubscription:
    """An rcl subscription of ``node`` that no executor sees (taken by the runner)."""

    def __init__(self, node, msg_type, topic: str, callback, qos, raw: bool = False):
        self.msg_type = msg_type
        self.raw = raw
        self.topic = topic
        self.callback = callback
        self.qos_profile = qos
        check_is_valid_msg_type(msg_type)      # also imports the type support, as create_subscription does
        self.handle = raw_subscription(node, msg_type, topic, qos)

    def get_publisher_count(self) -> int:
        with self.handle:
            return self.handle.get_publisher_count()

    def take(self):
        """The next message of the reader's history (its CDR bytes if ``raw``), or None."""
        with self.handle:
            r = self.handle.take_message(self.msg_type, self.raw)
        return None if r is None else r[0]

    def destroy(self):
        self.handle.destroy_when_not_in_use()


def loop_subscription(node, msg_type, topic: str, callback, qos, raw: bool = False):
    """The loop subscription of ``node`` (an :class:`ehs_ros.node.EhsNode`): direct take (default)
    or, with EHS_LOOP_TAKE=executor, a normal one.  Both return an object with
    ``get_publisher_count()``; ``raw``: the callback gets each message's CDR bytes.  A node may have one or more; ``node.loop_lock`` serialises their
    callbacks with the node's executor callbacks."""
    if not direct_take_enabled():
        lock = node.loop_lock

        def locked(msg):
            with lock:
                callback(msg)
        return node.create_subscription(msg_type, topic, locked, qos, raw=raw)
    sub = LoopSubscription(node, msg_type, topic, callback, qos, raw)
    node.loop_subscriptions.append(sub)
    return sub


class LoopWaiter:
    """Waits on the loop subscriptions of one node and dispatches what arrived."""

    def __init__(self, node, subs):
        self.node = node
        self.subs = list(subs)
        self.ws = wait_set(node.context, len(self.subs))
        self.handled = 0
        self.callback_s = 0.0       # time spent in the callbacks (the node's own work + its publishes)
        self.take_s = 0.0           # time spent taking (rmw take + conversion to a Python message)

    def spin_once(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for a loop message; run the callback of every message taken
        (all of the history, in order).  Returns the number of messages handled."""
        ws = self.ws
        ws.clear_entities()
        for s in self.subs:
            with s.handle:
                ws.add_subscription(s.handle)
        ws.wait(int(timeout_s * 1e9))
        n = 0
        lock = self.node.loop_lock
        for i, s in enumerate(self.subs):
            if not ws.is_ready("subscription", i):
                continue
            t0 = time.perf_counter()
            msg = s.take()          # one per wait: a second message makes the next wait return at once
            t1 = time.perf_counter()
            self.take_s += t1 - t0
            if msg is None:
                continue
            n += 1
            with lock:
                s.callback(msg)
            self.callback_s += time.perf_counter() - t1
        self.handled += n
        return n

    def summary(self) -> str:
        if not self.handled:
            return "loop subscriptions: no message"
        return (f"loop subscriptions: {self.handled} messages taken directly; per message take "
                f"{1e6 * self.take_s / self.handled:.1f} us, callback {1e6 * self.callback_s / self.handled:.1f} us")

    def destroy_wait_set(self):
        self.ws.destroy_when_not_in_use()
