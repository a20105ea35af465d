"""Print-ready AprilTag sheets: the tag at true size, quiet zone, labels, cut and placement marks.

Sheets are strictly black and white so the PDF can be stored losslessly (CCITT) and the printer has no grey
to dither at the tag's edges. The PNG records its DPI, so "print at 100 %" gives the true size.
"""

from __future__ import annotations

import math
import os

import cv2
import numpy as np

from firmware_py.localization.marker_map import Marker, MarkerMap, MarkerMapError
from firmware_py.localization.tag_image import ARUCO_DICTIONARIES, square_bits, tag_square

try:  # optional: only for the PNG's DPI record and the PDF; cv2 writes a plain PNG without it
    from PIL import Image
except ImportError:
    Image = None

M_PER_INCH = 0.0254
CROP_MARGIN_M = 0.012  # paper outside the cut line that carries the crop marks
MARK_LEN_M, MARK_GAP_M = 0.008, 0.002  # crop marks stop short of the cut corner so no ink is left on the tag
MIN_QUIET_M = 0.010  # quiet zone: at least one tag cell of white, and never under 10 mm
TEXT_CAP_M = 0.0035  # cap height of the sheet's text
ISO_A = [("A4", 210, 297), ("A3", 297, 420), ("A2", 420, 594), ("A1", 594, 841), ("A0", 841, 1189)]
_FONT = cv2.FONT_HERSHEY_SIMPLEX
# The AprilTag families OpenCV's aruco module can draw, by their AprilTag names (the robot's detector,
# pupil-apriltags, knows more; firmware_py.localization.marker_map checks the map against those).
PRINTABLE_FAMILIES = ARUCO_DICTIONARIES


def check_printable(mm: MarkerMap, path: str) -> None:
    """MarkerMapError unless OpenCV can draw the map's family (a valid map may use one it cannot)."""
    if mm.tag_family not in PRINTABLE_FAMILIES:
        raise MarkerMapError(path, "tag_family", f"{mm.tag_family!r} cannot be printed by this tool "
                             f"(it draws {', '.join(PRINTABLE_FAMILIES)})")


def tag_image(mm: MarkerMap, tag_id: int, side_px: int) -> np.ndarray:
    """The black square and its code, side_px wide (nearest-neighbour: every cell edge stays sharp)."""
    small = tag_square(tag_id, 1, mm.tag_family)  # one pixel per bit, canonical AprilTag orientation
    return cv2.resize(small, (side_px, side_px), interpolation=cv2.INTER_NEAREST)


def paper_for(w_mm: float, h_mm: float) -> str:
    for name, a, b in ISO_A:
        if (w_mm <= a and h_mm <= b) or (w_mm <= b and h_mm <= a):
            return name
    return "larger than A0"


def _text(img, s, org, scale, thick):
    cv2.putText(img, s, org, _FONT, scale, 0, thick, cv2.LINE_8)


def render_sheet(mm: MarkerMap, marker: Marker, dpi: int) -> tuple[np.ndarray, dict]:
    """The sheet (uint8, 0/255) and its layout in pixels: tag_px (black square side), tag_origin, cut rect."""
    ppm = dpi / M_PER_INCH
    side = round(mm.tag_size_m * ppm)
    quiet = round(max(side / square_bits(mm.tag_family), MIN_QUIET_M * ppm))  # ≥ one tag cell
    margin = round(CROP_MARGIN_M * ppm)
    cut = side + 2 * quiet
    scale = TEXT_CAP_M * ppm / cv2.getTextSize("H", _FONT, 1.0, 1)[0][1]
    thick = max(1, round(scale * 1.6))
    line_gap = round(1.0 * TEXT_CAP_M * ppm)

    lines = _sheet_lines(mm, marker, dpi)
    sizes = [cv2.getTextSize(s, _FONT, scale * k, thick)[0] for s, k in lines]
    width = max(cut + 2 * margin, max(w for w, _ in sizes) + 2 * margin)
    height = cut + 2 * margin + sum(h + line_gap for _, h in sizes) + line_gap
    w_mm, h_mm = width / ppm * 1000, height / ppm * 1000
    paper = paper_for(w_mm, h_mm)
    lines.append((f"sheet {w_mm:.0f} x {h_mm:.0f} mm (fits {paper})", 1.0))
    sizes.append(cv2.getTextSize(lines[-1][0], _FONT, scale, thick)[0])
    height += sizes[-1][1] + line_gap

    img = np.full((height, width), 255, np.uint8)
    cx0, cy0 = (width - cut) // 2, margin  # cut rectangle's top-left
    tx, ty = cx0 + quiet, cy0 + quiet  # black square's top-left
    img[ty : ty + side, tx : tx + side] = tag_image(mm, marker.id, side)
    _draw_crop_marks(img, cx0, cy0, cut, ppm)
    _draw_centre_marks(img, cx0, cy0, cut, side, quiet, ppm)
    _draw_top_label(img, marker.id, cx0, cy0, quiet, scale)
    yy = cy0 + cut + margin
    for (s, k), (_, h) in zip(lines, sizes):
        yy += h + line_gap
        _text(img, s, (margin, yy), scale * k, thick)
    layout = {
        "tag_px": side,
        "tag_origin": (tx, ty),
        "cut": (cx0, cy0, cut, cut),
        "paper": paper,
        "sheet_mm": (w_mm, h_mm),
    }
    return img, layout


def _sheet_lines(mm: MarkerMap, marker: Marker, dpi: int) -> list[tuple[str, float]]:
    """The text under the tag: (line, size relative to the body text)."""
    x, y, z = (float(v) for v in marker.position_m)
    size_mm = mm.tag_size_m * 1000
    yaw = marker.facing_yaw_rad
    return [
        (f"{mm.tag_family}  id {marker.id}", 1.6),
        (f"black square {size_mm:.1f} mm per side - print at {dpi} dpi, 100% scale (no fit to page),", 1.0),
        ("then measure the black square to check", 1.0),
        (f"position ({x:.3f}, {y:.3f}, {z:.3f}) m, facing yaw {yaw:.3f} rad ({math.degrees(yaw):.1f} deg)", 1.0),
        ("place the tag centre at the centre marks, 'top' edge up; cut at the corner marks", 1.0),
    ]


def _mark_sizes_px(ppm: float) -> tuple[int, int, int]:
    """Length, gap from the cut corner, and line thickness of the marks."""
    return round(MARK_LEN_M * ppm), round(MARK_GAP_M * ppm), max(1, round(0.0003 * ppm))


def _draw_crop_marks(img: np.ndarray, cx0: int, cy0: int, cut: int, ppm: float) -> None:
    """L-shaped pairs outside each cut corner, on the cut lines' continuations."""
    ln, gap, t = _mark_sizes_px(ppm)
    x1, y1 = cx0 + cut, cy0 + cut
    for (px, py), (sx, sy) in zip(
        [(cx0, cy0), (x1, cy0), (cx0, y1), (x1, y1)], [(-1, -1), (1, -1), (-1, 1), (1, 1)]
    ):
        cv2.line(img, (px + sx * gap, py), (px + sx * (gap + ln), py), 0, t)
        cv2.line(img, (px, py + sy * gap), (px, py + sy * (gap + ln)), 0, t)


def _draw_centre_marks(img: np.ndarray, cx0: int, cy0: int, cut: int, side: int, quiet: int, ppm: float) -> None:
    """Placement ticks across the cut line at the tag's centre lines, reaching only a quarter of the quiet
    zone inwards so they survive the cut and stay well clear of the black square."""
    ln, _, t = _mark_sizes_px(ppm)
    x1, y1 = cx0 + cut, cy0 + cut
    mx, my, inward = cx0 + quiet + side // 2, cy0 + quiet + side // 2, quiet // 4
    cv2.line(img, (mx, cy0 - ln), (mx, cy0 + inward), 0, t)
    cv2.line(img, (mx, y1 + ln), (mx, y1 - inward), 0, t)
    cv2.line(img, (cx0 - ln, my), (cx0 + inward, my), 0, t)
    cv2.line(img, (x1 + ln, my), (x1 - inward, my), 0, t)


def _draw_top_label(img: np.ndarray, tag_id: int, cx0: int, cy0: int, quiet: int, scale: float) -> None:
    """'top' in the outer third of the top quiet zone: the tag's orientation fixes the marker frame."""
    small = min(scale, (quiet / 3) / cv2.getTextSize("H", _FONT, 1.0, 1)[0][1])
    _text(img, f"top  id {tag_id}", (cx0 + quiet, cy0 + int(quiet / 3) + 1), small, max(1, round(small * 1.6)))


def write_sheets(mm: MarkerMap, out_dir: str, dpi: int, pdf: bool = True) -> list[str]:
    os.makedirs(out_dir, exist_ok=True)
    written = []
    for marker in mm.markers.values():  # file order
        img, _ = render_sheet(mm, marker, dpi)
        base = os.path.join(out_dir, f"{mm.tag_family}_id{marker.id:03d}")
        if Image is None:
            cv2.imwrite(base + ".png", img)
            written.append(base + ".png")
            continue
        pil = Image.fromarray(img).convert("1")  # the sheet is already 0/255: lossless bilevel
        pil.save(base + ".png", dpi=(dpi, dpi))
        written.append(base + ".png")
        if pdf:
            pil.save(base + ".pdf", "PDF", resolution=dpi)
            written.append(base + ".pdf")
    return written
