"""Generate the box's cube texture, deterministically from a seed.

Writes ``sim/assets/box_texture.png`` (for the MuJoCo scene) and the identical
``perception/models/box_texture.png`` (what the tracker learns from), laid out as a MuJoCo
cube texture ``gridsize="3 4" gridlayout=".U..LFRB.D.."``. Every face shows, seen upright
from outside:

* a dark band of width ``border`` along its edges (contrast against a medium-grey table for
  the silhouette, and a printed line of known polarity on the face for the moving edges);
* a label in the face's own saturated colour (the detector segments faces by hue), with a
  plain ``clean_margin`` ring inside the band;
* a "tabasco"-like print inside: lines of word-like dark blobs, white blobs, a large logo
  polygon, thin strokes; random sizes and positions (no repetitive pattern) for KLT corners.

Run: ``python -m perception.models.make_box_texture [--seed 5] [--cell 256]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from perception.box_model import DEFAULT_MODEL, BoxModel

REPO = Path(__file__).resolve().parents[2]
SIM_TEXTURE = REPO / "sim" / "assets" / "box_texture.png"
PX_PER_MM = 8.0  # design resolution of each face [px/mm]
DARK = (28, 28, 28)
WHITE = (245, 245, 245)


def _design_face(model: BoxModel, k: int, rng: np.random.Generator) -> np.ndarray:
    """Face ``k`` upright, (H, W, 3) uint8 RGB at PX_PER_MM."""
    f = model.faces[k]
    s = PX_PER_MM * 1000.0  # [px/m]
    W, H = round(f.width * s), round(f.height * s)
    img = np.empty((H, W, 3), np.uint8)
    img[:] = model.border_rgb
    b = round(model.border * s)
    img[b : H - b, b : W - b] = f.rgb
    m = round((model.border + model.clean_margin) * s)
    x0, y0, x1, y1 = m, m, W - m, H - m
    mm = PX_PER_MM
    # Large logo polygon (a star-like blob) somewhere in the upper half.
    cx = rng.uniform(x0 + 8 * mm, x1 - 8 * mm)
    cy = rng.uniform(y0 + 8 * mm, y0 + 0.45 * (y1 - y0))
    n = int(rng.integers(5, 9))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = rng.uniform(4 * mm, 9 * mm, n)
    poly = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], 1)
    cv2.fillPoly(img, [np.round(poly).astype(np.int32)], WHITE, cv2.LINE_AA)
    cv2.circle(img, (round(cx), round(cy)), round(2.5 * mm), DARK, -1, cv2.LINE_AA)
    # Lines of "words": dark rounded blobs of random length and height.
    y = y0 + 0.5 * (y1 - y0) if (y1 - y0) > 40 * mm else y0 + 1.5 * mm
    while y < y1 - 3 * mm:
        h = rng.uniform(1.8, 4.0) * mm
        x = x0 + rng.uniform(0, 3) * mm
        while x < x1 - 3 * mm:
            w = min(rng.uniform(2.0, 9.0) * mm, x1 - x)
            col = DARK if rng.random() < 0.8 else WHITE
            p0 = (round(x), round(y))
            p1 = (round(x + w), round(y + h))
            cv2.rectangle(img, p0, p1, col, -1, cv2.LINE_AA)
            if rng.random() < 0.5:  # a "letter" notch
                nx = round(x + rng.uniform(0.2, 0.8) * w)
                cv2.rectangle(img, (nx, round(y)), (nx + round(mm), round(y + 0.5 * h)), f.rgb, -1)
            x += w + rng.uniform(1.5, 4.0) * mm
        y += h + rng.uniform(1.5, 4.5) * mm
    # White and dark ellipses and strokes anywhere in the print area.
    for _ in range(int(rng.integers(6, 11))):
        c = (round(rng.uniform(x0, x1)), round(rng.uniform(y0, y1)))
        axes = (round(rng.uniform(1.0, 3.5) * mm), round(rng.uniform(1.0, 3.5) * mm))
        col = WHITE if rng.random() < 0.6 else DARK
        cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, col, -1, cv2.LINE_AA)
    for _ in range(int(rng.integers(2, 5))):
        p0 = (round(rng.uniform(x0, x1)), round(rng.uniform(y0, y1)))
        p1 = (round(rng.uniform(x0, x1)), round(rng.uniform(y0, y1)))
        cv2.line(img, p0, p1, DARK, round(0.8 * mm), cv2.LINE_AA)
    # Keep the band and the clean ring exact (drawings may have spilled over).
    ring = np.ones((H, W), bool)
    ring[y0:y1, x0:x1] = False
    lab = np.zeros((H, W), bool)
    lab[b : H - b, b : W - b] = True
    img[ring & lab] = f.rgb
    img[~lab] = model.border_rgb
    return img


def make_texture(model: BoxModel, seed: int = 5, cell: int = 256) -> np.ndarray:
    """(3 cell, 4 cell, 3) uint8 RGB cube texture of the box."""
    rng = np.random.default_rng(seed)
    rows, cols = model.texture_gridsize
    tex = np.zeros((rows * cell, cols * cell, 3), np.uint8)
    tex[:] = (128, 128, 128)
    s = PX_PER_MM * 1000.0
    for k, f in enumerate(model.faces):
        design = _design_face(model, k, rng)
        H, W = design.shape[:2]
        blurred = cv2.GaussianBlur(design, (0, 0), 0.6)
        sc = (np.arange(cell) + 0.5) / cell
        S, T = np.meshgrid(sc, sc)  # S: columns, T: rows
        P = f.cell_origin + S[..., None] * f.cell_s + T[..., None] * f.cell_t
        d = P - model.points[f.corners[0]]
        a = d @ f.right / f.width  # [m] along right
        b = d @ f.up / f.height  # [m] along up
        mx = (a * s - 0.5).astype(np.float32)
        my = (H - b * s - 0.5).astype(np.float32)
        src = blurred if W * H > 4 * cell * cell else design
        face = cv2.remap(src, mx, my, cv2.INTER_AREA, borderMode=cv2.BORDER_REPLICATE)
        idx = model.texture_gridlayout.index(f.cell)
        r, c = divmod(idx, cols)
        tex[r * cell : (r + 1) * cell, c * cell : (c + 1) * cell] = face
    return tex


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--cell", type=int, default=256, help="pixels per cube face")
    args = parser.parse_args(argv)
    model = BoxModel.load(DEFAULT_MODEL)
    tex = make_texture(model, args.seed, args.cell)
    bgr = np.ascontiguousarray(tex[..., ::-1])
    for out in (SIM_TEXTURE, model.texture_path):
        out.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out), bgr, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
