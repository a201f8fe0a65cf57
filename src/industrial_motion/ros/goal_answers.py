"""Calls into actionlib goal handles from one thread of their own (results, acceptance, feedback).

actionlib's Python ``ActionServer`` holds its lock (``ActionServer.lock``) while it runs the goal
and cancel callbacks, and every ``ServerGoalHandle.set_*`` / ``publish_feedback`` takes that lock.
The trajectory server's goal callback takes the server's own lock (to start the goal in the
executor), so the lock order is *actionlib, then server*. A thread that holds the server's lock,
or must not stall (the 200 Hz supervision that refills the hardware's buffer), may therefore never
call a goal handle: it would wait for a goal callback that may be building a long goal, or
deadlock with one that waits for the server's lock. It queues the call here instead; this thread
makes the calls in the order they were queued, so a goal is accepted before it is answered.
"""
import queue
import threading
import traceback

import rospy


class GoalAnswers:
    """FIFO of goal-handle calls, made by one daemon thread."""

    def __init__(self, name="goal_answers"):
        self._calls = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def call(self, method, *args):
        """Queue ``method(*args)`` (e.g. ``handle.set_succeeded, result, text``); never blocks."""
        self._calls.put((method, args))

    def _run(self):
        while True:
            method, args = self._calls.get()
            try:
                method(*args)
            except Exception:  # noqa: BLE001 -- one failed answer must not silence the next ones
                if rospy.is_shutdown():
                    return
                rospy.logerr("trajectory_server: answering a goal failed:\n%s", traceback.format_exc())
