"""Whether a call gives the GIL up while it runs, decided by the GIL itself and not by a clock.

The forced switch between threads (every sys.getswitchinterval() seconds, 5 ms by default) is
pushed out of reach, so the main thread can run only when the worker gives the GIL up by itself.
The worker repeats the call until the main thread has run once while the worker was inside it. A
call that keeps the GIL never lets the main thread run: the worker would loop forever, and a
watchdog (faulthandler, a C thread that needs no GIL) ends the process after `watchdog_seconds`
with every thread's stack. How fast the machine is changes only how soon a passing check ends.

Under pytest use the `assert_releases_the_gil` fixture (conftest.py): it lifts pytest's output
capture for the check, so that the watchdog's stacks reach the terminal before the process ends.
"""

import faulthandler
import sys
import threading
import time

# Far beyond any test run: no forced switch can happen before the watchdog fires.
_NO_FORCED_SWITCH_SECONDS = 1e5


def assert_releases_the_gil(call, watchdog_seconds=900):
    """Returns once `call` was seen giving the GIL up; ends the process (exit status 1, the
    threads' stacks on stderr) if it was not after `watchdog_seconds`."""
    state = {"phase": "starting", "stop": False, "calls": 0, "error": None}

    def work():
        try:
            while not state["stop"]:
                state["phase"] = "inside"
                call()
                state["phase"] = "between"
                state["calls"] += 1
        except BaseException as error:  # reported by the main thread
            state["error"] = error

    previous = sys.getswitchinterval()
    faulthandler.dump_traceback_later(watchdog_seconds, exit=True, file=sys.stderr)
    sys.setswitchinterval(_NO_FORCED_SWITCH_SECONDS)
    try:
        worker = threading.Thread(target=work, daemon=True)
        worker.start()
        # Sleeping hands the GIL to the worker; waking needs it back, which (no forced switch)
        # only a call releasing it inside can give while the worker loops.
        while state["phase"] != "inside" and state["error"] is None:
            time.sleep(0.001)
        seen = state["phase"]
        state["stop"] = True
        worker.join()
    finally:
        sys.setswitchinterval(previous)
        faulthandler.cancel_dump_traceback_later()
    if state["error"] is not None:
        raise state["error"]
    assert seen == "inside", seen
