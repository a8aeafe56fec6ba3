"""The Bresenham walk of ``skimage.draw.line`` as compiled steps (numba), shared by the kernels that follow lines.

A walk visits ``line_start``'s cell, then ``line_step``'s, ``dc`` times in all, then ends exactly at (r1, c1), as
skimage does. Along a steep line the walk swaps rows and columns: ``line_cell`` turns its state into (row, col).
"""

from __future__ import annotations

from sim_env.jit import kernel


@kernel(inline="always")
def line_start(r0, c0, r1, c1):
    """The walk's state (r, c, d) and constants (dr, dc, sr, sc, steep) from (r0, c0) towards (r1, c1)."""
    dr, dc = abs(r1 - r0), abs(c1 - c0)
    sc = 1 if c1 - c0 > 0 else -1
    sr = 1 if r1 - r0 > 0 else -1
    steep = dr > dc
    r, c = r0, c0
    if steep:
        r, c = c, r
        dr, dc = dc, dr
        sr, sc = sc, sr
    return r, c, 2 * dr - dc, dr, dc, sr, sc, steep


@kernel(inline="always")
def line_step(r, c, d, dr, dc, sr, sc):
    """The next state (r, c, d) along the major axis."""
    while d >= 0:
        r += sr
        d -= 2 * dc
    return r, c + sc, d + 2 * dr


@kernel(inline="always")
def line_cell(r, c, steep):
    """(row, col) of the walk's current cell."""
    return (c, r) if steep else (r, c)
