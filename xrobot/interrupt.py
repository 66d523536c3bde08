"""`kill` as Ctrl-C: the SIGTERM handler of the CLI and of a table's cell processes."""

from __future__ import annotations

import os

__all__ = ["terminate_as_interrupt"]

#: Python prints and drops an exception raised in a finalizer (``__del__``, a weakref callback),
#: a KeyboardInterrupt from a signal handler included; these files hold the weakref callbacks.
_FINALIZER_FILES = ("weakref.py", "_weakrefset.py")


def _in_finalizer(frame) -> bool:
    """Whether ``frame`` (or a frame it was called from) is a finalizer."""
    while frame is not None:
        code = frame.f_code
        if code.co_name == "__del__" or os.path.basename(code.co_filename) in _FINALIZER_FILES:
            return True
        frame = frame.f_back
    return False


def terminate_as_interrupt(signum, frame) -> None:
    """A SIGTERM handler that stops the program as Ctrl-C does (raises KeyboardInterrupt), and
    never loses the stop to a finalizer."""
    if _in_finalizer(frame):
        # raised here it would be dropped and the stop lost (a SIGTERM that arrived while h5py's
        # objects were being collected let a killed collection run to its end): send the signal
        # again from another thread a moment later, once the finalizer has returned
        import threading

        resend = threading.Timer(0.05, os.kill, (os.getpid(), signum))
        resend.daemon = True  # a program that ends first is not signalled at its exit
        resend.start()
        return
    raise KeyboardInterrupt
