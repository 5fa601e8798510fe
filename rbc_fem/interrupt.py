"""SIGTERM and SIGINT during a run: stop after the current step with a checkpoint, not between two.

Batch systems send SIGTERM before their time limit (SLURM: ``KillWait`` seconds before SIGKILL),
and users press Ctrl-C; a long run (the explicit reference period of issue 5 writes a checkpoint
every 20 000 steps, ~4 minutes) would otherwise lose everything since its last checkpoint.
:func:`rbc_fem.simulation.run_scene` holds an :class:`Interrupt` around its time loop: the first
signal only sets a flag; the loop finishes the step, writes ``checkpoint.npz`` and
``summary.json`` (status ``"interrupted by SIGTERM"``) and raises :class:`RunInterrupted`, and
``rbc-fem run`` exits with 128 + the signal number (143, 130). ``--restart`` continues bit for
bit. A second SIGINT raises KeyboardInterrupt at once. A signal the process ignores (SIGINT in a
background job of a non-interactive shell) stays ignored.

Under MPI the ranks agree on stopping by one collective every ``every`` steps (mpiexec forwards the
signal to every rank, but not at the same step).

:func:`deferred_signals` holds SIGTERM/SIGINT back during a block that must not be cut (a
checkpoint being written and renamed): the first and second signal are recorded and delivered,
in order, to the handlers in place before the block once it ends; a third abandons the block at
once (KeyboardInterrupt for SIGINT, SystemExit(128 + 15) for SIGTERM), so that a write hung on a
dead file system can still be stopped, and the block's own clean-up (removing its temporary file)
runs.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["Interrupt", "RunInterrupted", "deferred_signals"]


class RunInterrupted(Exception):
    """A run stopped by a signal after writing its checkpoint and summary."""

    def __init__(self, signal_name: str, summary: dict):
        self.signal_name, self.summary = signal_name, summary
        self.exit_code = 128 + int(signal.Signals[signal_name])
        step, leg = summary.get("step", summary["steps"]), summary["steps"]
        super().__init__(f"interrupted by {signal_name} at step {step} (t = {summary['t_end_s']:.6g} s)"
                         + (f", {leg} steps after the restart" if leg != step else ""))


class Interrupt:
    """Context manager: SIGTERM/SIGINT set :attr:`name`; :meth:`requested` says when to stop."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self, comm, every: int = 50):
        self.comm, self.every = comm, int(every)
        self.name: str | None = None
        self._old = {}

    def __enter__(self) -> Interrupt:
        if threading.current_thread() is threading.main_thread():  # handlers live in the main thread only
            for s in self.SIGNALS:
                if signal.getsignal(s) is not signal.SIG_IGN:  # an ignored signal stays ignored
                    self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

    def _handle(self, signum, frame) -> None:
        if self.name is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now
        self.name = self.name or signal.Signals(signum).name

    def requested(self, step: int) -> bool:
        """Whether the run stops after ``step``: at once on one rank; on several, at the next
        multiple of ``every`` steps, all ranks together (the signal's name from the first rank
        that got one)."""
        if self.comm.size == 1:
            return self.name is not None
        if step % self.every:
            return False
        names = [n for n in self.comm.allgather(self.name) if n]
        if names:
            self.name = names[0]
        return bool(names)


@contextlib.contextmanager
def deferred_signals(signals=Interrupt.SIGNALS, abandon_after: int = 3) -> Iterator[list[int]]:
    """Hold ``signals`` back during the block; yields the list of those received so far.

    The first ``abandon_after - 1`` signals are recorded; when the block ends (normally or by an
    exception) the previous handlers are put back and each recorded signal is raised again, in
    order, so the run's :class:`Interrupt` (or the default action: SIGTERM ends the process) sees
    it after the block. The ``abandon_after``-th signal raises in the block at once:
    KeyboardInterrupt for SIGINT, ``SystemExit(128 + signum)`` otherwise. Outside the main thread
    (where Python cannot set handlers) and for signals the process ignores, nothing changes.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def hold(signum, frame):
        received.append(signum)
        if len(received) >= abandon_after:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + signum)

    old = {}
    for s in signals:
        if signal.getsignal(s) is not signal.SIG_IGN:
            old[s] = signal.signal(s, hold)
    try:
        yield received
    finally:
        for s, h in old.items():
            signal.signal(s, signal.SIG_DFL if h is None else h)  # None: a handler not set from Python
        if len(received) < abandon_after:
            for s in received:  # delivered now to the handlers of before the block
                signal.raise_signal(s)
