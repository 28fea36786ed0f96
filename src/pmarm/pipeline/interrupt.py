"""Ctrl-C during a run of the command line: the first stops every controller after its current
trial (the finished trials are checkpointed, the run is resumable), the second stops at once.

A terminal's handler: it says what it does on stderr, as ``pmarm run`` and ``pmarm sweep`` do;
a Python caller of :func:`pmarm.reproduce` passes ``stop=`` instead (or none: a
KeyboardInterrupt then stops the run after the current trials, which are saved).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

__all__ = ["Interrupt"]


class Interrupt:
    """SIGINT during a run: the first stops every controller after its current trial (the
    finished trials are checkpointed, the run is resumable), the second stops at once."""
    def __init__(self, command: str, resume_cmd: str, *, newline: bool = False,
                 what: str = "stopping after the current trial", at_once: bool = True):
        self.command, self.resume_cmd = command, resume_cmd
        self.newline, self.what = newline, what  # newline: a progress bar may hold the line
        self.at_once = at_once  # False: a second Ctrl-C does not exit (the arm is being vented)
        self.event = threading.Event()
        self.previous = None
        self.main = threading.current_thread() is threading.main_thread()
        self.pid = os.getpid()  # a forked child (drawing figures) inherits the handler

    def is_set(self) -> bool:
        return self.event.is_set()

    def __enter__(self):
        if self.main:  # signal handlers live in the main thread only
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self.main:
            signal.signal(signal.SIGINT, self.previous if self.previous is not None
                          else signal.default_int_handler)

    def _handle(self, signum, frame) -> None:
        if os.getpid() != self.pid:
            return  # the Ctrl-C of the terminal reached a child too: the parent handles it
        nl = "\n" if self.newline else ""
        if self.event.is_set() and not self.at_once:
            print(f"{nl}pmarm {self.command}: the arm is being made safe; the run ends once it is",
                  file=sys.stderr, flush=True)
            return
        if self.event.is_set():
            sys.stdout.flush()
            print(f"{nl}pmarm {self.command}: interrupted again: stopped now; the trials "
                  f"finished before are kept; continue with: {self.resume_cmd}",
                  file=sys.stderr, flush=True)
            os._exit(130)
        self.event.set()
        print(f"{nl}pmarm {self.command}: interrupted: {self.what} (Ctrl-C again stops at "
              f"once)", file=sys.stderr, flush=True)
