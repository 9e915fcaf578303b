"""Services answered without holding the GIL through rmw: a loop process's parameters, lifecycle, e-stop.

Why (issue 36, item 4).  rclpy calls ``rcl_send_response`` with the GIL held (Jazzy's
rclpy/src/rclpy/service.cpp, ``Service::service_send_response``), and rmw_fastrtps's send waits up to
100 ms for the *new* client's response reader to be matched before it writes (rmw_fastrtps_shared_cpp,
rmw_response.cpp: ``wait_for_subscription(related_guid, 100 ms)``).  Every stock CLI call is a new
client - ``ros2 param list`` is several calls, ``ros2 lifecycle get`` one - so while the executor thread
answered, every other thread of the process stood still: the real-time loop showed ~333-ms gaps during
``ros2 param`` calls and the bridge missed the board's heartbeat (373-433 ms) during ``ros2 lifecycle
get``.

What.  A :class:`ServiceRelay` takes a node's services (``node._services``: the parameter services, the
lifecycle services, type description, any ``create_service``) out of the executor's view before the
node joins an executor, and serves them from one thread of its own:

* the thread waits on an rcl wait set holding those services (the wait releases the GIL), takes each
  request with ``rcl_take_request_with_info`` and sends each response with ``rcl_send_response``
  through ctypes (ehs_ros.rcl_direct) - a foreign call, so the GIL is released while rmw waits;
* the callbacks still run on the executor's thread (a guard condition of the node hands the requests
  over and the executor runs them), exactly where rclpy would have run them: a parameter change or a
  lifecycle transition keeps the concurrency it had (in the composed loop, a tick's slack).

A response that rmw could not send because the new client's reader was not matched within 100 ms
(RCL_RET_TIMEOUT: rclpy warns and the client's call is lost) is sent again, up to ``rcl_direct.SEND_TRIES`` times.

The services stay ordinary services of their node (same names, ``ros2 service list``, any client);
on :meth:`destroy` they are handed back to the node, whose ``destroy_node`` ends them as before.
"""
from __future__ import annotations

import threading
from collections import deque

from . import rcl_direct
from .rclpy_compat import guard_condition


class _Served:
    __slots__ = ("node", "service", "request_c", "response_c")

    def __init__(self, node, service):
        self.node = node
        self.service = service
        self.request_c = rcl_direct.MessageC(service.srv_type.Request)
        self.response_c = rcl_direct.MessageC(service.srv_type.Response)


class ServiceRelay:
    """Serve every service of ``nodes`` (created so far) off the executor, the callbacks on its thread.

    Build it after the nodes' services exist and *before* the nodes are added to an executor; the
    first node's executor runs the callbacks.  ``served``: the requests answered so far;
    ``errors``: what went wrong (a response a client did not wait for, ...)."""

    def __init__(self, *nodes):
        from rclpy.node import Node  # noqa: F401 - rclpy must be importable here
        self.nodes = nodes
        self.served_services: list[_Served] = []
        for node in nodes:
            for srv in list(node._services):        # noqa: SLF001 - rclpy keeps a node's services here
                self.served_services.append(_Served(node, srv))
                node._services.remove(srv)           # noqa: SLF001 - the executor no longer sees it
        self.served = 0
        self.errors: list[str] = []
        self._inbox: deque = deque()
        self._outbox: deque = deque()
        self._task_pending = False          # one executor task drains the inbox: a storm queues no more
        self._stop = threading.Event()
        ctx = nodes[0].context
        self._wake = guard_condition(ctx)                        # wakes the relay thread (responses, stop)
        from .rclpy_compat import wait_set_for
        self._ws = wait_set_for(ctx, n_services=len(self.served_services), n_guard_conditions=1)
        self._thread = threading.Thread(target=self._serve, name="service-relay", daemon=True)
        self._thread.start()

    # --- the relay thread --------------------------------------------------------------------------
    def _serve(self) -> None:
        ws = self._ws
        while not self._stop.is_set():
            ws.clear_entities()
            handles = [s.service.handle for s in self.served_services]
            for h in handles:
                with h:
                    ws.add_service(h)
            with self._wake:
                ws.add_guard_condition(self._wake)
            # requests taken before the node had an executor are handed over once it has one
            waiting = bool(self._inbox) and self.nodes[0].executor is None
            try:
                ws.wait(50_000_000 if waiting else -1)       # the GIL is released while it waits
            except Exception as e:  # noqa: BLE001 - a shut-down context ends the thread
                self.errors.append(f"wait: {e}")
                return
            if self._stop.is_set():
                return
            taken = False
            for i, s in enumerate(self.served_services):
                if ws.is_ready("service", i):
                    taken |= self._take_all(s)
            if taken or waiting:
                self._dispatch()
            self._send_all()

    def _take_all(self, s: _Served) -> bool:
        got = False
        while True:
            h = s.service.handle
            with h:
                req = rcl_direct.take_request(h.pointer, s.request_c)
            if req is None:
                return got
            self._inbox.append((s, req[0], req[1]))
            got = True

    def _send_all(self) -> None:
        while self._outbox:
            s, response, info = self._outbox.popleft()
            h = s.service.handle
            try:
                with h:
                    err = rcl_direct.send_response(h.pointer, info, response, s.response_c)
            except Exception as e:  # noqa: BLE001 - the service is being destroyed
                err = str(e)
            if err:
                # rmw gave up waiting for the client's reader (a client that went away): logged, not fatal
                what = f"{s.service.srv_name}: the response was not sent: {err}"
                self.errors.append(what)
                s.node.get_logger().warning(what)
            else:
                self.served += 1

    def _dispatch(self) -> None:
        """Hand the taken requests to the executor of the first node (a task: rclpy's EventsExecutor
        has no guard conditions; its create_task is safe from another thread and wakes its spin)."""
        ex = self.nodes[0].executor
        if ex is None:
            return                                           # not spun yet: the next take hands them over
        if self._task_pending:
            # the task handed over already has not started: it drains what arrived since (it clears the flag
            # before draining).  A storm of requests makes one task per executor slot, not one per request -
            # a composed loop runs one event per slot, and 1000 queued no-op tasks were 20 s of slots
            return
        self._task_pending = True
        ex.create_task(self._run_callbacks)

    # --- the executor's thread ---------------------------------------------------------------------
    def _run_callbacks(self) -> None:
        """Run the taken requests' callbacks where rclpy would run them.

        A callback that raises is logged with its traceback and answered as failed (``success`` False,
        ``message`` the error, where the response has them): an exception may not escape an executor
        task (rclpy's EventsExecutor crashed the process on one), and a client's bad request - rclpy's
        lifecycle raises on a transition the current state does not have - may not end the node."""
        self._task_pending = False
        try:
            while self._inbox:
                s, request, info = self._inbox.popleft()
                try:
                    response = s.service.callback(request, s.service.srv_type.Response())
                except Exception as e:  # noqa: BLE001 - reported and answered, the node serves on
                    import traceback
                    what = f"{type(e).__name__}: {e}".strip()
                    self.errors.append(f"{s.service.srv_name}: {what}")
                    s.node.get_logger().error(f"{s.service.srv_name}: the request failed: {what}\n"
                                              + traceback.format_exc().rstrip())
                    response = rcl_direct.failed_response(s.service.srv_type, what)
                self._outbox.append((s, response, info))
        finally:
            if self._outbox:
                self._wake.trigger_guard_condition()

    def destroy(self) -> None:
        """Stop the thread and hand the services back to their nodes (destroy_node ends them)."""
        self._stop.set()
        try:
            self._wake.trigger_guard_condition()
        except Exception:  # noqa: BLE001 - the context may be gone already
            pass
        self._thread.join(timeout=5.0)
        for s in self.served_services:
            if s.service not in s.node._services:    # noqa: SLF001
                s.node._services.append(s.service)   # noqa: SLF001
        self.served_services = []
        for h in (self._ws, self._wake):
            h.destroy_when_not_in_use()
