"""The ``monitorgp`` command. It parses options, calls the library's layers and prints.

Every user mistake (a bad option value, an unreadable or malformed file, an unusable store)
ends in one line on stderr, ``monitorgp: error: …``, and exit status 2 — never a traceback. Work
that cannot go on for a reason outside the command line (a Dask scheduler lost mid-experiment)
ends the same way with exit status 1; what was stored is kept, and the same command resumes.
Commands live in one module per concern; importing them registers them on ``app``.
"""

from __future__ import annotations

import sys

import typer

from .. import __version__
from . import analysis, atlas, evolution, experiments, judge, models, programs, yardsticks  # noqa: F401  (register the commands)
from .common import UserError, app
from .interrupts import Interrupted, signals_raise, status_of

__all__ = ["app", "main", "run"]


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"monitorgp {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """Learn an agent's monitoring strategy by genetic programming (Atkin & Cohen, 1993)."""


# ----------------------------------------------------------------------------- entry point


def _fail(message: str, status: int = 2) -> int:
    one_line = " ".join(str(message).split())
    print(f"monitorgp: error: {one_line}", file=sys.stderr)
    return status


def run(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status instead of exiting."""
    try:
        with signals_raise():
            result = app(args=argv, prog_name="monitorgp", standalone_mode=False)
    except UserError as exc:
        return _fail(str(exc))
    except Interrupted as exc:  # Ctrl-C or SIGTERM in a command that resumes: what is stored, how to go on
        print(f"monitorgp: {exc}", file=sys.stderr)
        return exc.status
    except KeyboardInterrupt as exc:
        print("monitorgp: interrupted", file=sys.stderr)
        return status_of(exc)
    except typer.Abort:
        print("monitorgp: interrupted", file=sys.stderr)
        return status_of(KeyboardInterrupt())
    except typer.TyperException as exc:  # usage errors: bad option values, unknown options
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        return _fail(message)
    except Exception as exc:
        # A Dask scheduler lost while work was in flight: not the user's mistake, exit status 1.
        # (Imported here: the experiment package is not needed to start the command line.)
        from ..experiment import ExecutorLost

        if isinstance(exc, ExecutorLost):
            return _fail(str(exc), 1)
        raise
    return result if isinstance(result, int) else 0


def main() -> None:
    sys.exit(run())
