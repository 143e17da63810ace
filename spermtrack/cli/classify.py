"""``spermtrack classify FILE``: path mode + confidence + features per track."""
from __future__ import annotations

from pathlib import Path

import typer

from . import _io_options as o
from ._app import EXIT_OK, EXIT_PROBLEMS, OutputFormat, app, emit, err_console, fail, load_tracks


@app.command()
def classify(
    file: Path = typer.Argument(..., help="Track file (canonical CSV/Parquet or any importer's format)."),
    format: str = typer.Option("auto", "--input-format", help="Importer (auto by suffix/content)."),
    out_format: OutputFormat = typer.Option(OutputFormat.table, "--format", help="Output: table, csv or json."),
    output: Path = typer.Option(None, "-o", "--output", help="Write the results to .csv/.parquet/.json."),
    beat_frequency: float = typer.Option(None, "--beat-frequency", help="Beat frequency [Hz] for all tracks "
                                         "(default: the sidecar's beat_frequency_hz, else estimated per track)."),
    min_confidence: float = typer.Option(None, "--min-confidence", help="Abstain ('unclassified') below this "
                                         "class probability (default 0.6)."),
    all_features: bool = typer.Option(False, "--features/--no-features",
                                      help="Table output: show every feature column (files and csv/json always do)."),
    training_table: Path = typer.Option(None, "--training-table", help="Fit the classifier on this feature table "
                                        "instead of the bundled one."),
    jobs: int = typer.Option(0, "--jobs", "-j", min=0, help="Worker processes (0: all available cores)."),
    scheduler: str = o.Scheduler,
) -> None:
    """Path mode (SR CR HR TR SS HL or unclassified), confidence, class probabilities and features per track.

    Exit 0 when every track was classified, 1 when some could not be (each still reported),
    2 on an unreadable file or unusable option.
    """
    from ..classify import classify as run
    from ..classify.model import default_classifier

    if beat_frequency is not None and beat_frequency <= 0:
        raise fail(f"--beat-frequency must be > 0, got {beat_frequency}")
    if min_confidence is not None and not 0 <= min_confidence <= 1:
        raise fail(f"--min-confidence must be in [0, 1], got {min_confidence}")
    tracks = load_tracks(file, format=format)
    try:
        clf = default_classifier(training_table)
    except (FileNotFoundError, ValueError) as exc:
        raise fail(str(exc))
    table = run(tracks, classifier=clf, beat_frequency=beat_frequency, min_confidence=min_confidence, n_jobs=jobs,
                scheduler=scheduler)
    n_bad = int((table["mode"] == "unclassified").sum())
    err_console.print(f"{file}: {len(table)} tracks, {len(table) - n_bad} classified, {n_bad} unclassified")
    for tid, status in zip(table["track_id"], table["mode_status"]):
        if status != "ok":  # reasons and notes
            err_console.print(f"  track {tid}: {status}", highlight=False)
    guessed = table[table["path_beat_frequency_source"] == "estimated"]
    if len(guessed):
        err_console.print(f"  note: beat frequency estimated from the track for {len(guessed)} track(s) "
                          f"(e.g. {guessed['track_id'].iloc[0]}: {guessed['path_beat_frequency_hz'].iloc[0]:.3g} per "
                          f"{tracks.time_unit}); give beat_frequency_hz in the sidecar or --beat-frequency",
                          highlight=False)
    shown = table
    if output is None and out_format == OutputFormat.table and not all_features:
        shown = table[["track_id", "mode", "mode_confidence", "mode_rule", "path_n_beats", "path_roll_deg_per_beat",
                       "path_avg_radius_ratio", "path_loop_rate", "path_centre_pass_fraction"]]
    emit(shown, out_format, output, title=f"path modes in {file}")
    input_errors = any(p.severity == "error" for p in tracks.problems)
    raise typer.Exit(EXIT_PROBLEMS if n_bad or input_errors else EXIT_OK)
