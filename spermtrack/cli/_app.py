"""The typer application and the output contract shared by every subcommand.

Results go to stdout (rich table by default, ``--format csv|json``) or to ``-o FILE``
(.csv, .parquet, .json); progress and messages go to stderr. Exit status: 0 success,
1 input had problems (every analysable track still reported), 2 unusable arguments
or unreadable files.
"""
from __future__ import annotations

import json
import math
import sys
from enum import Enum
from pathlib import Path

import typer
from rich.console import Console

app = typer.Typer(
    name="spermtrack",
    help="3D sperm-tracking analysis: import, validate, simulate, analyze, classify, CASA, "
    "lookup tables and asymmetry inference, rerun views.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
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


#: Messages, warnings and progress bars: never stdout.
err_console = Console(stderr=True, soft_wrap=True)  # never wrap messages: they are parsed and grepped

EXIT_OK, EXIT_PROBLEMS, EXIT_USAGE = 0, 1, 2


class OutputFormat(str, Enum):
    table = "table"
    csv = "csv"
    json = "json"


def fail(message: str, code: int = EXIT_USAGE) -> "typer.Exit":
    """Print ``message`` on stderr and return the Exit to raise."""
    err_console.print(f"[bold red]error:[/] {message}", highlight=False)
    return typer.Exit(code)


def _clean(v):
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return None
    if hasattr(v, "item") and not isinstance(v, (list, dict, str)):
        try:
            return _clean(v.item())
        except (ValueError, AttributeError):
            return v
    return v


def records(df) -> list[dict]:
    """DataFrame -> list of JSON-safe dicts (NaN -> null)."""
    return [{k: _clean(v) for k, v in row.items()} for row in df.to_dict(orient="records")]


def emit(df, fmt: OutputFormat = OutputFormat.table, output: Path | None = None, title: str | None = None,
         float_digits: int = 4) -> None:
    """Write a results table per the output contract.

    ``output`` decides by suffix (.csv, .parquet, .json); otherwise ``fmt`` picks the
    stdout rendering.
    """
    if output is not None:
        suffix = output.suffix.lower()
        if suffix == ".csv":
            df.to_csv(output, index=False)
        elif suffix in (".parquet", ".pq"):
            df.to_parquet(output, index=False)
        elif suffix == ".json":
            output.write_text(json.dumps(records(df), indent=1))
        else:
            raise fail(f"{output}: output suffix must be .csv, .parquet or .json")
        err_console.print(f"wrote {len(df)} rows to {output}")
        return
    if fmt == OutputFormat.csv:
        df.to_csv(sys.stdout, index=False)
    elif fmt == OutputFormat.json:
        sys.stdout.write(json.dumps(records(df), indent=1) + "\n")
    else:
        from rich.table import Table

        table = Table(title=title, show_lines=False)
        for c in df.columns:
            table.add_column(str(c), overflow="fold")
        for row in df.itertuples(index=False):
            cells = []
            for v in row:
                if isinstance(v, float):
                    cells.append("" if math.isnan(v) else f"{v:.{float_digits}g}")
                else:
                    cells.append(str(v))
            table.add_row(*cells)
        screen = Console()
        if not screen.is_terminal:  # piped or captured: print at the table's natural width, no folding
            natural = Console(width=100_000).measure(table).maximum
            screen = Console(width=max(80, natural))
        screen.print(table)


def load_tracks(path: Path, format: str = "auto", **options):
    """Read a track file or exit 2 with a clear message."""
    from ..io import read_tracks

    try:
        return read_tracks(path, format=format, **options)
    except (FileNotFoundError, IsADirectoryError, PermissionError, ValueError, KeyError, OSError) as exc:
        raise fail(f"{path}: {exc}")


def main() -> None:  # console-script entry point
    app()
