"""Ctrl-C and SIGTERM as exceptions in the main thread, never lost inside LLVM.

Python runs a signal's handler in the main thread at the next line of Python it executes. While
numba compiles a kernel (a replay's first run, or after an upgrade), that line can be inside one
of llvmlite's ctypes callbacks (LLVM calls back into Python to cache what it compiled), and
ctypes prints an exception raised in a callback and drops it: the KeyboardInterrupt was gone and
the command ran on to its end (about one Ctrl-C in six during a cold compile). So a handler that
finds itself in llvmlite's code raises nothing there: it hands the same signal to the main thread
again a moment later (``_thread.interrupt_main``), by when LLVM has returned. Ctrl-C raises
Interrupted, a KeyboardInterrupt of tiltlog's own: tiltlog.errors says why it needs one.
"""

from __future__ import annotations

import _thread
import signal
import threading

from tiltlog.errors import Interrupted, Terminated

RETRY_S = 0.05  # how soon a signal that arrived inside llvmlite is handed over again


def interrupt(signum, frame) -> None:
    """SIGINT: a KeyboardInterrupt (Interrupted, which says why its own class), as Python's own
    handler raises, once outside llvmlite."""
    if _defer(signum, frame):
        return
    raise Interrupted


def terminate(signum, frame) -> None:
    """SIGTERM raises Terminated, as Ctrl-C raises KeyboardInterrupt, so that the command's
    cleanup runs (a temporary output removed) and it ends with a sentence. A second SIGTERM
    ends the process at once."""
    if _defer(signum, frame):
        return
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise Terminated


def _defer(signum: int, frame) -> bool:
    """Whether the handler runs inside llvmlite (where ctypes would drop what it raised); if so,
    the signal is handed to the main thread again after RETRY_S. Any llvmlite frame on the
    stack counts: its callback calls numba's own code (the object cache), whose frame is the
    innermost one when the signal is handled there."""
    while frame is not None and "llvmlite" not in frame.f_code.co_filename:
        frame = frame.f_back
    if frame is None:
        return False
    timer = threading.Timer(RETRY_S, _thread.interrupt_main, args=(signum,))
    timer.daemon = True
    timer.start()
    return True
