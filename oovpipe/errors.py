"""The one exception type that the CLI turns into a single clear error line, and the stop signals."""

import signal


class UserError(Exception):
    """Bad input from the user: the message names the file, the problem and what to do."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Python raises ``KeyboardInterrupt`` for SIGINT, so that ``kill`` stops
    a run as Ctrl-C does: outputs finished, a summary of the work done."""


def raise_terminated(signum, frame) -> None:
    """A SIGTERM handler (the CLI's callback installs it)."""
    raise Terminated


def signal_name(e: KeyboardInterrupt) -> str:
    return "SIGTERM" if isinstance(e, Terminated) else "SIGINT"


def exit_code(signal_or_name: KeyboardInterrupt | str) -> int:
    """The shell's code for a run stopped by a signal: 128 + its number (SIGINT 130, SIGTERM 143)."""
    name = signal_or_name if isinstance(signal_or_name, str) else signal_name(signal_or_name)
    return 128 + int(getattr(signal, name))
