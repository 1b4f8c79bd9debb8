"""The process behind ``jaxbrach <command> ...`` (also ``python -m jaxbrach``); the commands
themselves are in :mod:`jaxbrach.commands`.

User errors (a bad config, a missing file, an output place that cannot be written)
print one line naming the file and field and exit with status 2, before any work where
they can be seen then; they never end in a traceback. Ctrl-C exits 130, SIGTERM 143,
each with a line saying so, from the first moment (the handlers are installed before JAX is
imported) and within about two seconds even inside a long compiled call
(``_interrupt.Watchdog``).
"""

from __future__ import annotations

import sys

from ._interrupt import Watchdog, acknowledge  # light: no JAX
from .commands import build_parser  # light: the commands import JAX when they run

__all__ = ["build_parser", "main"]


class Terminated(BaseException):
    """SIGTERM arrived (outside a search, which stops cleanly on it by itself)."""


def _on_sigterm(signum, frame):
    acknowledge(signum)
    raise Terminated


def _on_sigint(signum, frame):
    acknowledge(signum)
    raise KeyboardInterrupt


def _signal_cause(exc: BaseException):
    """Terminated or KeyboardInterrupt if one is in ``exc``'s chain of causes, else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, (Terminated, KeyboardInterrupt)):
            return type(exc) if isinstance(exc, Terminated) else KeyboardInterrupt
        exc = exc.__cause__ or exc.__context__
    return None


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    old, watchdog = {}, None
    try:  # first, before anything slow is imported (the commands import JAX)
        if threading.current_thread() is threading.main_thread():
            for sig, h in ((signal.SIGTERM, _on_sigterm), (signal.SIGINT, _on_sigint)):
                old[sig] = signal.signal(sig, h)
            watchdog = Watchdog()  # a signal in a long compiled call: out within ~2 s
        return _main(argv)
    except KeyboardInterrupt:  # (arrived before _main's own handlers)
        print("jaxbrach: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("jaxbrach: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except Exception as exc:  # a signal's exception that Python wrapped on its way: raised
        # inside __set_name__ during an import it comes out as RuntimeError, its cause ours
        cause = _signal_cause(exc)
        if cause is None:
            raise
        print(f"jaxbrach: {'terminated (SIGTERM)' if cause is Terminated else 'interrupted'}",
              file=sys.stderr)
        return 143 if cause is Terminated else 130
    finally:
        if watchdog is not None:
            watchdog.close()
        for sig, h in old.items():
            signal.signal(sig, signal.SIG_DFL if h is None else h)


def _main(argv: list[str] | None) -> int:
    from ._errors import ConfigError, SimulationError
    from ._startup import configure, parse_devices

    try:
        args = build_parser().parse_args(argv)
        # before JAX starts (see _startup)
        configure(None if args.devices is None else
                  parse_devices(str(args.devices), "command line", "--devices"), args.no_cache)
        return args.func(args)
    except (ConfigError, SimulationError) as exc:
        print(f"jaxbrach: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a failure of the system, not of a config: still one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"jaxbrach: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"jaxbrach: interrupted{': ' + str(exc) if str(exc) else ''}", file=sys.stderr)
        return 130
    except Terminated:
        print("jaxbrach: terminated (SIGTERM)", file=sys.stderr)
        return 143


if __name__ == "__main__":
    raise SystemExit(main())
