"""The node's executor: rclpy's SingleThreadedExecutor, without rebuilding everything on every wake.

rclpy's executor, on every wake, filters each entity list of each node in Python, enters every handle,
builds a new wait set, then after the wait makes a Task and a coroutine per ready entity and triggers
its own guard condition twice, so every message costs a second, empty round. With 4 subscriptions, 7
parameter services, a timer and 10 QoS event handlers that is most of the node's time between its
wait returning and its obstacle callback (bench/latency_trace.py: woke->take).

`NodeExecutor` keeps one wait set and the entity lists until an entity or node is added or removed
(rclpy calls `wake()` then), re-adds the handles to the wait set before each wait (rcl requires it),
and calls each ready callback directly, in the order rclpy's executor does (timers, subscriptions,
guard conditions, clients, services) but for waitables (the QoS event handlers): rclpy serves them
first, this executor last (checking the 10 of them on each wake came before the obstacle take).
Callbacks run one at a time in the spinning thread, so callback groups have nothing to exclude and
are not consulted; a callback that is a coroutine runs as a Task (resumed on later spins until
done). Shutdown is rclpy's: `shutdown()` ends a spin, and a context shut down (SIGINT, SIGTERM)
raises ExternalShutdownException.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, TimeoutObject
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.task import Future, Task
from rclpy.timer import Timer
from rclpy.waitable import NumberOfEntities, Waitable

__all__ = ["NodeExecutor"]


@dataclass
class _Entities:
    """What one wait set waits on, with the handles it holds (entered: not destroyed while in use)."""

    wait_set: Any
    handles: list[Any]
    subscriptions: dict[int, Subscription]  # by handle pointer, in wait-set order
    timers: dict[int, Timer]
    guards: dict[int, GuardCondition]  # the nodes' guard conditions (not the executor's own)
    clients: dict[int, Client]
    services: dict[int, Service]
    waitables: list[Waitable]
    own: list[Any] = field(default_factory=list)  # the executor's guard conditions' handles


class NodeExecutor(Executor):
    """A single-threaded executor that keeps its wait set between wakes (see the module docstring)."""

    def __init__(self, *, context: Context | None = None) -> None:
        self._entities: _Entities | None = None  # held by the spinning thread only, released when a spin ends
        self._stale = True
        super().__init__(context=context)

    def wake(self) -> None:
        """Entities or nodes changed (or shutdown): the spinning thread rebuilds the wait set before its next
        wait. Any thread may call this; the handles are let go by the spinning thread only (never while waiting)."""
        self._stale = True
        super().wake()

    def spin(self) -> None:
        """Execute callbacks until shutdown, holding the handles across wakes."""
        try:
            while self._context.ok() and not self._is_shutdown:
                self._spin_once(None)
        finally:
            self._release()

    def spin_once(self, timeout_sec: float | None = None) -> None:
        try:
            self._spin_once(timeout_sec)
        finally:
            self._release()

    def spin_once_until_future_complete(self, future: Future,
                                        timeout_sec: float | TimeoutObject | None = None) -> None:
        future.add_done_callback(lambda _: self.wake())
        self.spin_once(timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else timeout_sec)

    # ------------------------------------------------------------------ internals
    def _release(self) -> None:
        """Let go of the wait set and the handles (a destroyed entity is freed now)."""
        entities, self._entities = self._entities, None
        if entities is not None:
            for handle in reversed(entities.handles):
                handle.__exit__(None, None, None)

    def _build(self) -> _Entities:
        nodes = self.get_nodes()
        held: list[Any] = []

        def usable(entities: list, handle_of) -> list:
            kept = []
            for entity in entities:
                handle = handle_of(entity)
                try:
                    handle.__enter__()
                except Exception:  # destroyed meanwhile (InvalidHandle): not waited on
                    continue
                held.append(handle)
                kept.append(entity)
            return kept

        try:
            subscriptions = usable([s for n in nodes for s in n.subscriptions], lambda e: e.handle)
            timers = usable([t for n in nodes for t in n.timers], lambda e: e.handle)
            guards = usable([g for n in nodes for g in n.guards], lambda e: e.handle)
            clients = usable([c for n in nodes for c in n.clients], lambda e: e.handle)
            services = usable([s for n in nodes for s in n.services], lambda e: e.handle)
            waitables = usable([w for n in nodes for w in n.waitables], lambda e: e)
            own = usable([g for g in (self._guard, self._sigint_gc) if g is not None], lambda e: e.handle)
            count = NumberOfEntities(len(subscriptions), len(guards) + len(own), len(timers), len(clients),
                                     len(services))
            for waitable in waitables:
                count += waitable.get_num_entities()
            context = self._context.handle
            assert context is not None  # rclpy.init'ed: an executor needs a live context
            with context:
                wait_set = _rclpy.WaitSet(count.num_subscriptions, count.num_guard_conditions, count.num_timers,
                                          count.num_clients, count.num_services, count.num_events, context)
        except BaseException:
            for handle in reversed(held):
                handle.__exit__(None, None, None)
            raise
        return _Entities(wait_set, held, {s.handle.pointer: s for s in subscriptions},
                         {t.handle.pointer: t for t in timers}, {g.handle.pointer: g for g in guards},
                         {c.handle.pointer: c for c in clients}, {s.handle.pointer: s for s in services},
                         waitables, [g.handle for g in own])

    def _spin_once(self, timeout_sec: float | None) -> None:
        if self._is_shutdown:
            return
        if self._tasks:
            self._run_tasks()  # as rclpy's executor: tasks in progress first, then wait for new work
        if self._stale:
            self._stale = False
            self._release()
        entities = self._entities
        if entities is None:
            entities = self._entities = self._build()
        wait_set = entities.wait_set
        wait_set.clear_entities()
        for sub in entities.subscriptions.values():
            wait_set.add_subscription(sub.handle)
        for client in entities.clients.values():
            wait_set.add_client(client.handle)
        for srv in entities.services.values():
            wait_set.add_service(srv.handle)
        for timer in entities.timers.values():
            wait_set.add_timer(timer.handle)
        for guard in entities.guards.values():
            wait_set.add_guard_condition(guard.handle)
        for handle in entities.own:
            wait_set.add_guard_condition(handle)
        for waitable in entities.waitables:
            waitable.add_to_wait_set(wait_set)
        wait_set.wait(-1 if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9))
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        if entities.timers:
            for pointer in wait_set.get_ready_entities("timer"):
                ready_timer = entities.timers.get(pointer)
                if ready_timer is not None and ready_timer.handle.is_timer_ready():  # rcl: cancelled ones too
                    ready_timer.handle.call_timer()
                    self._call(ready_timer.callback)
        for pointer in wait_set.get_ready_entities("subscription"):
            ready = entities.subscriptions.get(pointer)
            taken = None if ready is None else self._take(ready)
            if ready is not None and taken is not None:
                if ready._callback_type is Subscription.CallbackType.MessageOnly:
                    self._call(ready.callback, taken[0])
                else:
                    self._call(ready.callback, *taken)
        if entities.guards:
            for pointer in wait_set.get_ready_entities("guard_condition"):
                ready_guard = entities.guards.get(pointer)
                if ready_guard is not None and ready_guard.callback is not None:
                    self._call(ready_guard.callback)
        if entities.clients:
            for pointer in wait_set.get_ready_entities("client"):
                ready_client = entities.clients.get(pointer)
                if ready_client is not None:
                    self._take_response(ready_client)
        if entities.services:
            for pointer in wait_set.get_ready_entities("service"):
                ready_srv = entities.services.get(pointer)
                if ready_srv is not None:
                    self._serve(ready_srv)
        for waitable in entities.waitables:  # last (rclpy: first): QoS events are news, obstacles are urgent
            if waitable.is_ready(wait_set):
                self._run_waitable(waitable)

    @staticmethod
    def _take(sub: Subscription) -> tuple | None:
        """The subscription's next message and its info, None if there is none (a method: bench traces it)."""
        return sub.handle.take_message(sub.msg_type, sub.raw)

    def _call(self, callback, *args) -> None:
        """Run a callback now; a coroutine it returns runs as a Task until done."""
        result = callback(*args)
        if inspect.iscoroutine(result):
            self._start(result)

    def _start(self, coroutine) -> None:
        task = Task(coroutine, executor=self)
        with self._tasks_lock:
            self._tasks.append((task, None, None))
        task()
        self._check(task)

    def _run_tasks(self) -> None:
        """Resume the tasks not done (create_task, coroutine callbacks), newest first as rclpy's executor."""
        with self._tasks_lock:
            tasks = [t for t, _, _ in self._tasks if not t.done()]
        for task in reversed(tasks):
            if not task.executing() and not task.done():
                task()
                self._check(task)
        with self._tasks_lock:
            self._tasks = [entry for entry in self._tasks if not entry[0].done()]

    @staticmethod
    def _check(task: Task) -> None:
        if task.done() and task.exception() is not None:
            raise task.exception()

    def _run_waitable(self, waitable: Waitable) -> None:
        data = waitable.take_data()
        for future in waitable._futures:
            future._set_executor(self)
        self._start(waitable.execute(data))

    def _take_response(self, client: Client) -> None:
        srv_type: Any = client.srv_type
        header, response = client.handle.take_response(srv_type.Response)
        if header is None:
            return
        try:
            future = client.get_pending_request(header.request_id.sequence_number)
        except KeyError:
            return  # the request was cancelled
        future._set_executor(self)
        future.set_result(response)

    def _serve(self, srv: Service) -> None:
        srv_type: Any = srv.srv_type
        request, header = srv.handle.service_take_request(srv_type.Request)
        if header is None:
            return
        response = srv.callback(request, srv_type.Response())
        if inspect.iscoroutine(response):
            async def respond(pending=response) -> None:
                srv.send_response(await pending, header)

            self._start(respond())
        else:
            srv.send_response(response, header)
