"""``anicov study NAME | FILE.toml [--out DIR] [--no-progress] [--no-figures]``.

Runs a centralized study in this process and writes ``results.json`` (and, for runs in
continuous time, ``tracking_error.csv``) and the figures into ``--out`` (default
``out/<study name>``). Exit codes: 0 done, 2 bad study file.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from contextlib import contextmanager
from pathlib import Path

from anicov.fields import InputError

from .config import builtin_studies, load_study


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov study``."""
    parser.description = (
        "Run a centralized numerical study of the paper's Section 5 and "
        "write results.json and its figures."
    )
    parser.add_argument(
        "study",
        metavar="STUDY",
        help="a built-in study ("
        + ", ".join(builtin_studies())
        + ") or a path to a study TOML file",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=None,
        help="output folder (default: out/<study name>)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--no-figures", action="store_true", help="write results.json only")


def _tqdm_progress(enabled: bool):
    from tqdm import tqdm

    @contextmanager
    def progress(description: str, total: int):
        bar = tqdm(
            total=total,
            desc=description,
            unit="step",
            file=sys.stderr,
            disable=not enabled,
            dynamic_ncols=True,
            leave=True,
        )

        def callback(step: int, cost: float) -> None:
            bar.update(1)
            if step % 10 == 1:
                bar.set_postfix_str(f"H={cost:.6g}", refresh=False)

        try:
            yield callback
        finally:
            bar.total = bar.n  # a converged run ends early: show it as complete
            bar.refresh()
            bar.close()

    return progress


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov study``."""
    try:
        config = load_study(args.study)
    except InputError as exc:
        print(f"anicov study: {exc}", file=sys.stderr)
        return 2
    from .runner import results_document, run_study, tracking_rows

    out_dir = args.out if args.out is not None else Path("out") / config.name
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(
            f"anicov study: --out: cannot create {str(out_dir)!r}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 2
    result = run_study(config, _tqdm_progress(not args.no_progress))
    document = results_document(result)
    results_path = out_dir / "results.json"
    results_path.write_text(json.dumps(document, allow_nan=False) + "\n", encoding="utf-8")
    written = [results_path]
    rows = tracking_rows(result)
    if rows:
        tracking_path = out_dir / "tracking_error.csv"
        with tracking_path.open("w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(["label", "step", "t_s", "agent", "error"])
            writer.writerows(rows)
        written.append(tracking_path)
    if not args.no_figures:
        from .figures import write_figures

        written += write_figures(result, out_dir)
    print(summary_text(document, result.elapsed_s), file=sys.stderr)
    for path in written:
        print(path)
    return 0


def summary_text(document: dict, elapsed_s: float) -> str:
    """A short table of the runs for the terminal."""
    lines = [
        f"study {document['study']['name']}: {len(document['runs'])} run(s) in {elapsed_s:.1f} s",
        f"{'run':>14} {'N':>4} {'steps':>6} {'conv':>5} {'settle':>6} "
        f"{'final H':>12} {'± bound':>8} {'min dist':>9} {'max|p-C|':>9} {'s':>6}",
    ]
    for r in document["runs"]:
        min_d = r["min_distance"]
        label = r["label"]
        if r.get("common_theta") is not None:
            label = f"common {r['common_theta']:.3f}"
        lines.append(
            f"{label:>14} {r['n']:>4} {r['steps']:>6} "
            f"{'yes' if r['converged'] else 'no':>5} {r['settling_step']:>6} "
            f"{r['final_cost']:>12.6g} {r['final_cost_error_bound']:>8.2g} "
            f"{(f'{min_d:.3g}' if min_d is not None else '-'):>9} "
            f"{r['final_centroid_gap']:>9.2g} {r['elapsed_s']:>6.1f}"
        )
    comparison = document.get("orientation_comparison")
    if comparison is not None:
        parts = [f"fixed H = {comparison['fixed']['final_cost']:.6g}"]
        if "best_common" in comparison:
            best = comparison["best_common"]
            parts.append(f"best common θ = {best['theta']:.4f} rad: H = {best['final_cost']:.6g}")
        parts.append(f"optimised H = {comparison['optimised']['final_cost']:.6g}")
        certain = "" if comparison["best_is_certain"] else " (within the error bounds)"
        lines.append("orientation: " + "; ".join(parts) + f"; best: {comparison['best']}" + certain)
    tracking = document.get("tracking_comparison")
    if tracking is not None:
        improvement = tracking["improvement"]
        lines.append(
            "tracking: mean |C - p| over the last half: single_integrator "
            f"{tracking['single_integrator']['mean_tracking_error_last_half']:.4g}, tvd "
            f"{tracking['tvd']['mean_tracking_error_last_half']:.4g}"
            + ("" if improvement is None else f" ({improvement:.3g} times smaller)")
        )
    return "\n".join(lines)
