"""The ``gphdm`` command: argument parsing, one subcommand per job, and uniform error handling.

``main(argv=None) -> int`` never raises (except SystemExit from nothing): wrong input of any kind
(:class:`~gphdm.errors.GPHDMError`, a bad argument, a missing or unwritable file) prints exactly one line
``gphdm: error: <what and where>`` on stderr and returns 2; an unexpected exception prints one line and
returns 1 (``--debug`` prints its traceback instead); Ctrl-C (SIGINT) returns 130 and SIGTERM 143, after
``gphdm train`` has written its checkpoint.
"""

from __future__ import annotations

import signal
import sys
import traceback
import warnings

from gphdm.cli.context import Interrupted
from gphdm.cli.parser import PROG, UsageError, build_parser  # noqa: F401  (build_parser: for tests)
from gphdm.errors import GPHDMError

def _dispatch(command: str):
    """The function that runs a subcommand (one table; each module holds its command)."""
    from gphdm.cli import compare, demo, evaluate, explore, generate, plot, recognize, train

    module = {"demo": demo, "train": train, "evaluate": evaluate, "generate": generate, "plot": plot,
              "compare": compare, "explore": explore, "embed": recognize, "recognize": recognize}[command]
    return getattr(module, f"cmd_{command}")  # looked up now, so that a patched cmd_<name> is the one run


# ---------------------------------------------------------------------------------- signals
class Signals:
    """SIGINT and SIGTERM become KeyboardInterrupt; while ``defer`` is set (inside training with a
    checkpoint) the first one is held until :meth:`poll` (called between iterations), so the checkpoint
    is always written from a finished iteration. A second signal while one is held raises at once."""

    def __init__(self):
        self.received: int | None = None
        self.defer = False
        self.pending = False
        self._old = {}

    def handler(self, signum, frame):
        self.received = signum
        if self.defer and not self.pending:
            self.pending = True
            return
        raise KeyboardInterrupt

    def poll(self):
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    def install(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self.handler)
            except (ValueError, OSError):  # not the main thread: leave signals alone
                pass

    def restore(self):
        for s, h in self._old.items():
            try:
                signal.signal(s, h)
            except (ValueError, OSError):
                pass
        self._old.clear()

    @property
    def status(self) -> int:
        return 128 + int(self.received) if self.received else 130


SIGNALS = Signals()


# ---------------------------------------------------------------------------------- main
def _one_line(text) -> str:
    return " ".join(str(text).split())


def _error(msg: str) -> None:
    print(f"{PROG}: error: {_one_line(msg)}", file=sys.stderr, flush=True)


def _showwarning(message, category, filename, lineno, file=None, line=None):
    print(f"{PROG}: warning: {_one_line(message)}", file=sys.stderr, flush=True)


def _os_message(exc: OSError) -> str:
    what = exc.strerror or type(exc).__name__
    where = exc.filename if exc.filename is not None else ""
    return f"{what}: {where}" if where else _one_line(exc)


def _auto_threads():
    """(1, note) when the machine is already busy (1-minute load >= its cores), else (None, "").

    torch's threads spin-wait for each other; on oversubscribed cores a 2-thread run of gphdm was
    measured 4x slower than a 1-thread one, while on idle cores the extra threads help.
    """
    import os

    try:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        return None, ""
    if cores > 1 and load >= cores:
        return 1, f"1 CPU thread, as the machine is busy (load {load:.1f} on {cores} cores; --threads overrides)"
    return None, ""


def main(argv=None) -> int:
    """Run the ``gphdm`` command line with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    except UsageError as exc:
        _error(exc)
        return 2
    debug = bool(getattr(args, "debug", False))
    from gphdm.cli import context

    context.THREADS_NOTE = ""
    threads = getattr(args, "threads", None)
    context.THREADS_GIVEN = threads  # --threads overrides fit()'s own choice for small problems too
    if threads is None:
        threads, context.THREADS_NOTE = _auto_threads()
    old_threads = None
    if threads:
        import torch

        old_threads = torch.get_num_threads()
        torch.set_num_threads(int(threads))

    old_show = warnings.showwarning
    SIGNALS.received, SIGNALS.pending, SIGNALS.defer = None, False, False
    SIGNALS.install()
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _showwarning
            # the training loop converts loss terms with float(); torch warns about it on every step
            warnings.filterwarnings("ignore", message="Converting a tensor with requires_grad=True")
            return int(_dispatch(args.command)(args, SIGNALS) or 0)
    except Interrupted as exc:
        return exc.status
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        name = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}.get(SIGNALS.received, "Ctrl-C")
        print(f"{PROG}: interrupted ({name})", file=sys.stderr, flush=True)
        return SIGNALS.status
    except GPHDMError as exc:
        if debug:
            traceback.print_exc()
        _error(exc)
        return 2
    except OSError as exc:  # missing or unwritable files
        if debug:
            traceback.print_exc()
        _error(_os_message(exc))
        return 2
    except Exception as exc:  # noqa: BLE001 - the one place that turns surprises into one line
        if debug:
            traceback.print_exc()
        _error(f"unexpected {type(exc).__name__}: {exc} (this is a bug; run with --debug for the traceback)")
        return 1
    finally:
        SIGNALS.defer = False
        SIGNALS.restore()
        warnings.showwarning = old_show
        if old_threads is not None:  # main() may run inside a bigger program (or a test session)
            import torch

            torch.set_num_threads(old_threads)


if __name__ == "__main__":
    raise SystemExit(main())
