"""Build the bundled path-mode training table (and evaluate the classifier on a held-out grid).

Reproducible: the same arguments give the same table (seeded augmentations)::

    python -m spermtrack.classify.train --workers 2 -o mode_training_features.csv
    python -m spermtrack.classify.train --evaluate-only --report out/mode_eval.md
    python -m spermtrack.classify.train --model-only

writes ``mode_training_features.csv`` in the current folder (``-o`` elsewhere;
``--replace-bundled``: the package's own ``spermtrack/data/mode_training_features.csv``) and the
classifier fitted on it, ``mode_classifier.npz`` next to it (``--model-only``: refit the model on the
existing table, about 2 s; the model records the table's sha256 and is used only while they agree).
The table takes about 6 minutes on 2 cores: 462
simulations, each reused for ``--n-aug`` augmented tracks, and 400 analytic swimmers) and, with ``--evaluate``, the
held-out confusion matrices (clean and sigma = 0.2 um at 50 fps) as Markdown.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .evaluate import confusion, evaluation_table
from .library import Augmentation, analytic_points, build_library, compact, grid_points, random_points
from .forest import file_sha256
from .model import MODEL_FILE, bundled_model_path, default_classifier, fit_training_table, training_table_path


def _progress(label):
    t0 = time.time()

    def show(done, total):
        print(f"\r{label}: {done}/{total} points, {time.time() - t0:.0f} s", end="", file=sys.stderr, flush=True)
        if done == total:
            print(file=sys.stderr)

    return show


def report_markdown(cms: dict) -> str:
    """Confusion matrices as Markdown tables with their accuracies."""
    lines = []
    for name, cm in cms.items():
        lines.append(f"**{name}** ({cm.attrs['n']} held-out points): agreement {100 * cm.attrs['accuracy']:.1f} %\n")
        cols = [str(c) for c in cm.columns]
        lines.append("| rule \\ classifier | " + " | ".join(cols) + " |")
        lines.append("|---" * (len(cols) + 1) + "|")
        for mode, row in cm.iterrows():
            lines.append(f"| {mode} | " + " | ".join(str(int(v)) for v in row) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m spermtrack.classify.train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-o", "--output", type=Path, default=None,
                    help="training table to write (default: ./mode_training_features.csv; read by --evaluate-only, "
                         "default there: the bundled table)")
    ap.add_argument("--replace-bundled", action="store_true",
                    help="write the package's bundled training table instead (what the classifier fits on)")
    ap.add_argument("--n-asymmetry", type=int, default=6, help="B / kappa0 grid points (default 6)")
    ap.add_argument("--n-out-of-plane", type=int, default=12, help="alpha / tau log grid points (default 12, plus 0)")
    ap.add_argument("--n-random", type=int, default=150, help="random points on top of the grid (default 150)")
    ap.add_argument("--n-analytic", type=int, default=400,
                    help="analytic screw-path swimmers (no simulation; default 400, 5 tracks each)")
    ap.add_argument("--n-aug", type=int, default=10, help="augmented tracks per simulation (default 10; x3 for planar beats)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--evaluate", action="store_true", help="also evaluate on the held-out grid")
    ap.add_argument("--evaluate-only", action="store_true", help="evaluate the existing table only")
    ap.add_argument("--model-only", action="store_true", help="refit and store the classifier on the existing table")
    ap.add_argument("--model", type=Path, default=None,
                    help="fitted model file (default: the bundled file, or mode_classifier.npz next to --output)")
    ap.add_argument("--report", type=Path, default=None, help="write the evaluation (Markdown) here")
    ap.add_argument("--eval-table", type=Path, default=None, help="save the evaluation features (CSV)")
    args = ap.parse_args(argv)

    if args.replace_bundled and args.output is not None:
        ap.error("give -o/--output or --replace-bundled, not both")
    if args.output is not None:
        out = args.output
    elif args.replace_bundled or args.evaluate_only or args.model_only:
        out = training_table_path()
    else:
        out = Path(training_table_path().name)
    if not args.evaluate_only and not args.model_only:
        pts = (grid_points(args.n_asymmetry, args.n_out_of_plane) + random_points(args.n_random, seed=args.seed)
               + analytic_points(args.n_analytic, seed=args.seed + 1))
        table = build_library(pts, Augmentation(n=args.n_aug), workers=args.workers, seed=args.seed,
                              progress=_progress("training library"))
        out.parent.mkdir(parents=True, exist_ok=True)
        header = (f"# spermtrack path-mode training table: python -m spermtrack.classify.train "
                  f"--n-asymmetry {args.n_asymmetry} --n-out-of-plane {args.n_out_of_plane} --n-random {args.n_random} "
                  f"--n-analytic {args.n_analytic} "
                  f"--n-aug {args.n_aug} "
                  f"--seed {args.seed}\n")
        with open(out, "w", encoding="utf-8") as fh:
            fh.write(header)
            compact(table).to_csv(fh, index=False, float_format="%.4g")
        print(f"wrote {len(table)} rows ({table['point'].nunique()} swimmers) to {out}", file=sys.stderr)
        print(table.groupby("label")["point"].nunique().to_string(), file=sys.stderr)
    if not args.evaluate_only:
        # the model goes next to its table: the bundled one only when the table is the bundled one
        model = args.model or (bundled_model_path() if out == training_table_path() else out.with_name(MODEL_FILE))
        fit_training_table(out).save(model, file_sha256(out))
        print(f"wrote the fitted classifier to {model}", file=sys.stderr)
    if args.evaluate or args.evaluate_only:
        clf = default_classifier(None if out == training_table_path() else out)  # as the classify command uses it (stored model, 0.6 threshold)
        held_out = grid_points(args.n_asymmetry, args.n_out_of_plane, offset=True)
        ev = evaluation_table(held_out, workers=args.workers)
        if args.eval_table:
            ev.to_csv(args.eval_table, index=False)
        text = report_markdown(confusion(ev, clf))
        print(text)
        if args.report:
            args.report.parent.mkdir(parents=True, exist_ok=True)
            args.report.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
