"""The typer application, its one error boundary and its one console.

Results go to stdout (a table by default, ``--format csv|json``) or to ``-o FILE``
(.csv, .parquet, .json, written atomically with a ``FILE.meta.json`` units sidecar);
progress and messages go to stderr. Exit status: 0 success, 1 the input had problems
(every analysable track is still reported), 2 unusable arguments, unreadable input or an
unexpected error (one line on stderr; ``SPERMTRACK_DEBUG=1`` prints the traceback).
"""
from __future__ import annotations

import os
import sys
import traceback
import unicodedata
from collections.abc import Sequence
from typing import Any

import typer
from rich.console import Console

try:  # typer >= 0.2x ships its own copy of click, and raises that copy's exceptions
    from typer._click import exceptions as _cx
except ImportError:  # older typer runs on the click package
    from click import exceptions as _cx  # type: ignore[no-redef]
from typer.core import TyperGroup

EXIT_OK, EXIT_PROBLEMS, EXIT_USAGE = 0, 1, 2


def safe(text: object) -> str:
    """``text`` with control characters (escape sequences, newlines, CR) written as ``\\xNN``.

    Track ids and paths come from user files: they must not move the cursor, recolour the
    terminal or split a message over several lines.
    """
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() or (c == " ") else
                   (c.encode("unicode_escape").decode("ascii") if unicodedata.category(c)[0] == "C" else c)
                   for c in s)


def _console(**kw: Any) -> Console:
    # markup, emoji and highlighting off: "[um]", "[/x]" and "a:b:c" in ids and paths print as written
    return Console(markup=False, emoji=False, highlight=False, **kw)


#: Messages, warnings and progress bars: never stdout; never wrapped (they are parsed and grepped).
err_console = _console(stderr=True, soft_wrap=True)


def say(message: str) -> None:
    """One message line on stderr (control characters escaped, no markup, no wrapping)."""
    err_console.print(safe(message), soft_wrap=True)


def fail(message: str, code: int = EXIT_USAGE) -> typer.Exit:
    """Print ``error: message`` on stderr and return the Exit to raise."""
    say(f"error: {message}")
    return typer.Exit(code)


class _Boundary(TyperGroup):
    """Every way a command can end becomes an exit status and at most one line on stderr.

    Usage errors (bad option values, missing arguments) and any exception a command does not
    handle exit 2 with ``error: ...``; ``SPERMTRACK_DEBUG=1`` adds the traceback.
    """

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, windows_expand_args: bool = True, **extra: Any) -> Any:
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, windows_expand_args=windows_expand_args, **extra)
        except _cx.NoArgsIsHelpError as exc:  # bare `spermtrack` (or a group): the help, as click does
            typer.echo(exc.format_message(), err=True)
            code = EXIT_USAGE
        except _cx.UsageError as exc:
            hint = ""
            if exc.ctx is not None and exc.ctx.command is not self:
                hint = f" (see: spermtrack {exc.ctx.command.name} --help)"
            say(f"error: {exc.format_message()}{hint}")
            code = EXIT_USAGE
        except _cx.ClickException as exc:
            say(f"error: {exc.format_message()}")
            code = EXIT_USAGE
        except typer.Exit as exc:
            code = exc.exit_code
        except (typer.Abort, KeyboardInterrupt):
            say("error: interrupted")
            code = 130
        except BrokenPipeError:
            code = EXIT_PROBLEMS
        except Exception as exc:
            if os.environ.get("SPERMTRACK_DEBUG"):
                traceback.print_exc(file=sys.stderr)
            say(f"error: {type(exc).__name__}: {exc} (unexpected; SPERMTRACK_DEBUG=1 shows the traceback)")
            code = EXIT_USAGE
        else:
            code = rv if isinstance(rv, int) else EXIT_OK
        if standalone_mode:
            sys.exit(code)
        return code


app = typer.Typer(
    name="spermtrack",
    cls=_Boundary,
    help="3D sperm-tracking analysis: import, validate, simulate, analyze, classify, CASA, "
    "lookup tables and asymmetry inference, rerun views.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help keeps "[um]", "[s]", "[deg]" as written
    context_settings={"max_content_width": 120},
)


def _version(value: bool) -> None:
    if value:
        from .._version import __version__

        typer.echo(f"spermtrack {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """3D sperm-tracking analysis (see `spermtrack COMMAND --help`)."""


def main() -> None:  # console-script entry point
    app()


# The output helpers used to live here; commands written against that layout keep working.
from ._output import OutputFormat, emit, records  # noqa: E402
from ._inputs import load_tracks  # noqa: E402

__all__ = ["app", "main", "fail", "say", "safe", "err_console", "emit", "records", "load_tracks", "OutputFormat",
           "EXIT_OK", "EXIT_PROBLEMS", "EXIT_USAGE"]
