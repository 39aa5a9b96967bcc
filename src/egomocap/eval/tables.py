"""One markdown table for benchmarks that compare fits of the same sequences: the mean of each
variant first, then every sequence under each variant."""

from __future__ import annotations

import numpy as np


def fmt(column: str, value: float) -> str:
    """A metric's cell: a dash for NaN, three decimals for the scale error, one elsewhere."""
    return "–" if not np.isfinite(value) else f"{value:.3f}" if column == "scale_error" else f"{value:.1f}"


def comparison_table(names: list[str], variants: list[tuple[str, str]], results: dict[str, list[dict]],
                     columns: list[tuple[str, str]], variant_header: str,
                     extra: tuple[str, list[str], str] | None = None) -> list[str]:
    """Markdown lines: ``| sequence | [extra] | variant_header | columns... |``, a **mean** row per
    variant (``variants``: key, label; ``results[key]``: one metrics dict per sequence of
    ``names``), then each sequence's rows. ``extra``: (header, one cell per sequence, its mean
    cell), a column describing the sequences."""
    head = ["sequence"] + ([extra[0]] if extra else []) + [variant_header] + [h for _, h in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, label in variants:
        mean = {c: float(np.nanmean([m[c] for m in results[key]])) for c, _ in columns}
        cells = ["**mean**"] + ([extra[2]] if extra else []) + [label] + [fmt(c, mean[c]) for c, _ in columns]
        lines.append("| " + " | ".join(cells) + " |")
    for i, name in enumerate(names):
        for key, label in variants:
            cells = [name] + ([extra[1][i]] if extra else []) + [label] + [fmt(c, results[key][i][c]) for c, _ in columns]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def print_and_write(lines: list[str], out_dir, name: str) -> str:
    """Print the table and write it as ``out_dir/name`` (when ``out_dir`` is given); the text."""
    from pathlib import Path

    text = "\n".join(lines) + "\n"
    print(text)
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / name).write_text(text)
    return text
