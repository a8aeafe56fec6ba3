"""The paper's published Tables I, II and III (objects gathered at the cutoff, mean +- std over training runs).

Transcribed from the paper's LaTeX source. Keys: table -> (team, layout) -> variant -> (mean, std).
"""

from __future__ import annotations

Cell = tuple[float, float]

TABLE_I_LAYOUTS = {
    "lifting_4": ("small_empty", "small_divider", "large_empty", "large_doors", "large_tunnels", "large_rooms"),
    "pushing_4": ("small_empty", "small_divider", "large_empty"),
    "lifting_2_pushing_2": ("large_empty", "large_doors", "large_rooms"),
    "lifting_2_throwing_2": ("large_empty", "large_doors"),
}

_TABLE_I = {
    ("lifting_4", "small_empty"): ((9.54, 0.16), (7.92, 0.86)),
    ("lifting_4", "small_divider"): ((9.44, 0.46), (8.07, 0.75)),
    ("lifting_4", "large_empty"): ((18.86, 0.85), (15.58, 3.80)),
    ("lifting_4", "large_doors"): ((19.57, 0.25), (13.96, 2.32)),
    ("lifting_4", "large_tunnels"): ((19.00, 0.47), (11.89, 5.96)),
    ("lifting_4", "large_rooms"): ((19.52, 0.38), (16.56, 1.53)),
    ("pushing_4", "small_empty"): ((9.51, 0.20), (8.73, 0.54)),
    ("pushing_4", "small_divider"): ((9.50, 0.24), (8.40, 0.78)),
    ("pushing_4", "large_empty"): ((19.51, 0.53), (18.86, 0.72)),
    ("lifting_2_pushing_2", "large_empty"): ((19.52, 0.17), (16.51, 4.27)),
    ("lifting_2_pushing_2", "large_doors"): ((19.55, 0.18), (17.44, 0.63)),
    ("lifting_2_pushing_2", "large_rooms"): ((19.51, 0.24), (18.51, 0.75)),
    ("lifting_2_throwing_2", "large_empty"): ((19.51, 0.67), (12.46, 4.34)),
    ("lifting_2_throwing_2", "large_doors"): ((19.50, 0.45), (6.21, 4.12)),
}

_TABLE_II = {
    ("rescue_4", "small_empty"): ((9.56, 0.28), (9.08, 0.45)),
    ("rescue_4", "large_empty"): ((19.52, 0.21), (18.49, 0.72)),
}

TABLE_III_VARIANTS = ("ours", "binary", "line", "circle", "spatial", "nonspatial", "base", "history", "predicted",
                      "predicted_with_history")  # fmt: skip
_TABLE_III_ROWS = {
    "small_empty": "9.54 0.16 9.25 0.27 9.56 0.15 9.19 0.33 9.33 0.43 8.38 0.52 7.92 0.86 9.29 0.16 8.95 0.32 "
    "9.05 0.30",
    "small_divider": "9.44 0.46 9.28 0.49 8.98 0.89 9.55 0.16 9.47 0.37 8.73 0.85 8.07 0.75 9.20 0.61 8.69 0.90 "
    "9.11 0.43",
    "large_empty": "18.86 0.85 19.51 0.47 19.43 0.17 17.41 3.75 18.36 0.94 18.15 0.54 15.58 3.80 17.88 1.56 18.18 1.32 "
    "18.29 1.45",
    "large_doors": "19.57 0.25 18.38 1.98 17.84 1.16 17.89 1.43 18.43 0.52 14.07 1.89 13.96 2.32 16.14 2.15 17.84 1.55 "
    "18.81 0.94",
    "large_tunnels": "19.00 0.47 18.95 0.75 18.11 1.96 19.51 0.42 18.65 0.87 12.43 1.73 11.89 5.96 18.08 1.35 "
    "18.74 0.81 18.07 1.89",
    "large_rooms": "19.52 0.38 18.59 0.99 18.84 0.96 19.51 0.31 19.15 0.57 17.55 0.30 16.56 1.53 17.84 0.58 18.97 0.34 "
    "19.35 0.19",
}


def _pairs(text: str) -> list[Cell]:
    values = [float(v) for v in text.split()]
    return list(zip(values[::2], values[1::2], strict=True))


TABLES: dict[str, dict[str, object]] = {
    "I": {
        "title": "Table I: foraging performance",
        "variants": ("ours", "base"),
        "cells": {row: dict(zip(("ours", "base"), cells, strict=True)) for row, cells in _TABLE_I.items()},
    },
    "II": {
        "title": "Table II: search and rescue performance",
        "variants": ("ours", "base"),
        "cells": {row: dict(zip(("ours", "base"), cells, strict=True)) for row, cells in _TABLE_II.items()},
    },
    "III": {
        "title": "Table III: comparisons and ablations (4 lifting robots)",
        "variants": TABLE_III_VARIANTS,
        "cells": {
            ("lifting_4", layout): dict(zip(TABLE_III_VARIANTS, _pairs(text), strict=True))
            for layout, text in _TABLE_III_ROWS.items()
        },
    },
}
