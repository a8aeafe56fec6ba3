"""Printable marker sheets (PNG, or PDF through matplotlib) at true size: every robot, object and corner marker of
a layout, each labelled with its id and what it goes on, with a 10 cm scale bar to check the printer's scale."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np

from sim_real.errors import RealSetupError
from sim_real.markers import MarkerLayout

A4 = (0.210, 0.297)
MARGIN = 0.012
GAP = 0.008  # between markers, room for the cut and the label
LABEL = 0.006


def sheet_pages(layout: MarkerLayout, dpi: int = 300, page: tuple[float, float] = A4) -> list[np.ndarray]:
    """The sheets as uint8 images at ``dpi``: markers in id order, rows filled left to right, pages as needed."""
    px = dpi / 0.0254  # pixels per metre
    w, h = round(page[0] * px), round(page[1] * px)
    pages: list[np.ndarray] = []
    current, x, y, row_h = None, MARGIN, MARGIN + 0.012, 0.0

    def new_page() -> np.ndarray:
        image = np.full((h, w), 255, np.uint8)
        bar = round(0.1 * px)
        x0, y0 = round(MARGIN * px), round(MARGIN * px)
        cv2.rectangle(image, (x0, y0), (x0 + bar, y0 + max(2, round(0.002 * px))), 0, -1)
        cv2.putText(image, "10 cm: print at 100 %", (x0 + bar + 10, y0 + round(0.003 * px)), cv2.FONT_HERSHEY_SIMPLEX,
                    dpi / 300, 0, max(1, dpi // 150))  # fmt: skip
        pages.append(image)
        return image

    for marker_id in sorted(layout.markers):
        spec = layout.markers[marker_id]
        cell = spec.side * 1.5  # the white quiet zone around it
        if current is None or x + cell > page[0] - MARGIN:
            x, y, row_h = MARGIN, y + row_h + GAP, 0.0
        if current is None or y + cell + LABEL > page[1] - MARGIN:
            current, x, y, row_h = new_page(), MARGIN, MARGIN + 0.012, 0.0
        side = round(spec.side * px)
        x0, y0 = round((x + spec.side * 0.25) * px), round((y + spec.side * 0.25) * px)
        current[y0 : y0 + side, x0 : x0 + side] = layout.marker_image(marker_id, side)
        cv2.rectangle(current, (round(x * px), round(y * px)), (round((x + cell) * px), round((y + cell) * px)), 200, 1)
        cv2.putText(current, f"{marker_id}: {spec.name}", (round(x * px), round((y + cell + LABEL * 0.8) * px)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.35 * dpi / 300, 0, max(1, dpi // 300))  # fmt: skip
        x += cell + GAP
        row_h = max(row_h, cell + LABEL)
    return pages


def write_sheet(layout: MarkerLayout, out: Path, dpi: int = 300) -> list[Path]:
    """Write the sheets to ``out``: ``.png`` (one file per page, ``name-<n>.png`` beyond the first) or ``.pdf``."""
    out = Path(out)
    pages = sheet_pages(layout, dpi)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".png":
        paths = [out if i == 0 else out.with_name(f"{out.stem}-{i + 1}.png") for i in range(len(pages))]
        for path, image in zip(paths, pages, strict=True):
            cv2.imwrite(str(path), image)
        return paths
    if out.suffix == ".pdf":
        if importlib.util.find_spec("matplotlib") is None:
            raise RealSetupError("writing a PDF needs matplotlib: pip install 'spatial-intention-maps[viz]', or "
                                 "write a .png")  # fmt: skip
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backends.backend_pdf import PdfPages
        from matplotlib.figure import Figure

        with PdfPages(out) as pdf:
            for image in pages:
                fig = Figure(figsize=(A4[0] / 0.0254, A4[1] / 0.0254), dpi=dpi)
                fig.figimage(image, cmap="gray", vmin=0, vmax=255, origin="upper")  # pixel for pixel: true size
                pdf.savefig(fig, dpi=dpi)
        return [out]
    raise RealSetupError(f"marker sheet {out} must end in .png or .pdf")
