"""CAD model of the box: corners, faces, edges, printed lines, textures, visibility.

File format (TOML, ``perception/models/box.toml``)
-------------------------------------------------
``size``            [m] extent along the box's x, y, z axes (frame o at the centre).
``border``          [m] width of the dark band printed along every face edge.
``clean_margin``    [m] plain label colour between the band and the printed pattern.
``border_rgb``      uint8 RGB of the band.
``texture``         PNG file (relative to the TOML file) laid out as a MuJoCo cube texture.
``texture_gridsize`` / ``texture_gridlayout``  the MuJoCo ``gridsize`` / ``gridlayout``.
``points``          (8, 3) corners in o [m].
``[[faces]]``       ``name``; ``corners``: 4 point indices (bottom-left, bottom-right, top-right,
                    top-left seen from outside, i.e. counter-clockwise about the outward normal);
                    ``cell``: the letter of the cube-map cell; ``cell_origin``, ``cell_s``,
                    ``cell_t``: the face point at cell coordinates (s, t) is
                    ``P(s, t) = cell_origin + s cell_s + t cell_t`` with s (columns) and t (rows)
                    in [0, 1]; ``rgb``: label colour.

Edges are the 12 segments shared by two faces (derived from the faces). Besides the box's own
edges, every face carries four printed lines, the inner boundary of its dark band, which the
moving-edge tracker follows like ViSP follows CAD lines.

Visibility (ViSP ``vpMbtPolygon::isVisible``): a face is visible from the camera when its
outward normal points towards the camera centre,
``n_o . (oPc - P_face) > 0`` with ``oPc = -oRc^T ... `` the camera centre in o; for a convex
box a visible face is entirely unoccluded by the box itself. A box edge is a *silhouette*
when exactly one of its two faces is visible; an edge between two visible faces lies between
two dark bands and carries no step, so only silhouettes and printed lines are tracked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import tomllib

from core.errors import ConfigError

MODELS_DIR = Path(__file__).resolve().parent / "models"
DEFAULT_MODEL = MODELS_DIR / "box.toml"


@dataclass(frozen=True)
class Face:
    """One planar face of the box."""

    name: str
    corners: tuple[int, int, int, int]  # bottom-left, bottom-right, top-right, top-left
    cell: str  # MuJoCo cube-map cell letter
    cell_origin: np.ndarray  # (3,) [m] P(s=0, t=0)
    cell_s: np.ndarray  # (3,) [m] dP/ds
    cell_t: np.ndarray  # (3,) [m] dP/dt
    rgb: tuple[int, int, int]
    normal: np.ndarray  # (3,) outward unit normal in o
    centre: np.ndarray  # (3,) [m]
    right: np.ndarray  # (3,) [m] bottom-right - bottom-left
    up: np.ndarray  # (3,) [m] top-left - bottom-left

    @property
    def width(self) -> float:
        """[m] extent along ``right``."""
        return float(np.linalg.norm(self.right))

    @property
    def height(self) -> float:
        """[m] extent along ``up``."""
        return float(np.linalg.norm(self.up))


@dataclass(frozen=True)
class ModelLine:
    """A 3D segment the moving-edge tracker follows.

    ``polarity`` is the sign of the intensity step seen when crossing the line along
    ``outward`` (the in-plane direction pointing away from the face interior): -1 for a printed
    line (bright label -> dark band), +1 for a silhouette (dark band -> brighter background).
    """

    p0: np.ndarray  # (3,) [m] in o
    p1: np.ndarray  # (3,) [m] in o
    outward: np.ndarray  # (3,) unit, in o
    faces: tuple[int, ...]  # faces that must be visible (printed line) or the adjacent faces
    kind: str  # "silhouette" | "printed"
    polarity: int


@dataclass(frozen=True)
class BoxModel:
    """The box's geometry and appearance, loaded from the TOML CAD file."""

    size: np.ndarray  # (3,) [m]
    points: np.ndarray  # (8, 3) [m]
    faces: tuple[Face, ...]
    border: float  # [m]
    clean_margin: float  # [m]
    border_rgb: tuple[int, int, int]
    texture_path: Path
    texture_gridsize: tuple[int, int]
    texture_gridlayout: str
    edges: tuple[tuple[int, int, int, int], ...] = field(default=())  # (i, j, face_a, face_b)

    @staticmethod
    def load(path: str | Path = DEFAULT_MODEL) -> BoxModel:
        """Read and validate a CAD file."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"cannot read box model {path}: {exc}") from exc
        try:
            points = np.asarray(data["points"], dtype=float)
            size = np.asarray(data["size"], dtype=float)
            faces = []
            for f in data["faces"]:
                idx = tuple(int(i) for i in f["corners"])
                P = points[list(idx)]
                right, up = P[1] - P[0], P[3] - P[0]
                n = np.cross(right, up)
                faces.append(
                    Face(
                        name=str(f["name"]),
                        corners=idx,  # type: ignore[arg-type]
                        cell=str(f["cell"]),
                        cell_origin=np.asarray(f["cell_origin"], dtype=float),
                        cell_s=np.asarray(f["cell_s"], dtype=float),
                        cell_t=np.asarray(f["cell_t"], dtype=float),
                        rgb=tuple(int(c) for c in f["rgb"]),  # type: ignore[arg-type]
                        normal=n / np.linalg.norm(n),
                        centre=P.mean(axis=0),
                        right=right,
                        up=up,
                    )
                )
            model = BoxModel(
                size=size,
                points=points,
                faces=tuple(faces),
                border=float(data["border"]),
                clean_margin=float(data["clean_margin"]),
                border_rgb=tuple(int(c) for c in data["border_rgb"]),  # type: ignore[arg-type]
                texture_path=path.parent / str(data["texture"]),
                texture_gridsize=tuple(int(v) for v in data["texture_gridsize"]),  # type: ignore[arg-type]
                texture_gridlayout=str(data["texture_gridlayout"]),
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"malformed box model {path}: {exc!r}") from exc
        model._validate()
        object.__setattr__(model, "edges", model._derive_edges())
        return model

    def _validate(self) -> None:
        if self.points.shape != (8, 3):
            raise ConfigError("box model: need 8 corner points")
        for f in self.faces:
            if np.dot(f.normal, f.centre) <= 0:
                raise ConfigError(f"box model: face {f.name} corners are not counter-clockwise")
            for s, t in ((0, 0), (1, 0), (0, 1), (1, 1)):
                p = f.cell_origin + s * f.cell_s + t * f.cell_t
                if np.min(np.linalg.norm(self.points[list(f.corners)] - p, axis=1)) > 1e-6:
                    raise ConfigError(f"box model: cell of face {f.name} misses its corners")
        if not 0 < self.border < 0.5 * float(np.min(self.size)):
            raise ConfigError("box model: border out of range")

    def _derive_edges(self) -> tuple[tuple[int, int, int, int], ...]:
        owners: dict[tuple[int, int], list[int]] = {}
        for k, f in enumerate(self.faces):
            for a in range(4):
                i, j = f.corners[a], f.corners[(a + 1) % 4]
                owners.setdefault((min(i, j), max(i, j)), []).append(k)
        edges = []
        for (i, j), fs in sorted(owners.items()):
            if len(fs) != 2:
                raise ConfigError(f"box model: edge {i}-{j} is not shared by two faces")
            edges.append((i, j, fs[0], fs[1]))
        return tuple(edges)

    # ------------------------------------------------------------------ geometry
    def face_label_corners(self, k: int, inset: float | None = None) -> np.ndarray:
        """(4, 3) [m] corners of face ``k`` moved ``inset`` (default: the band) inwards."""
        f = self.faces[k]
        d = self.border if inset is None else inset
        P = self.points[list(f.corners)]
        r, u = f.right / f.width, f.up / f.height
        offs = np.array([r + u, -r + u, -r - u, r - u]) * d
        return P + offs

    @cached_property
    def _face_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(normals (6, 3), centres (6, 3) [m])`` of the faces, in o."""
        return (
            np.array([f.normal for f in self.faces]),
            np.array([f.centre for f in self.faces]),
        )

    def _face_view(self, cMo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(n . (oPc - centre), |oPc - centre| [m])`` (6,) each, ``oPc = -R^T t`` the camera
        centre in o."""
        R, t = cMo[:3, :3], cMo[:3, 3]
        normals, centres = self._face_arrays
        d = -R.T @ t - centres
        return (normals * d).sum(axis=1), np.sqrt((d * d).sum(axis=1))

    def visible_faces(self, cMo: np.ndarray, min_cos: float = 0.0) -> np.ndarray:
        """(6,) bool: faces whose outward normal points at the camera.

        cos(angle) = n . (oPc - centre) / |oPc - centre| > ``min_cos``.
        """
        dot, dist = self._face_view(cMo)
        return dot > min_cos * dist

    def face_cosines(self, cMo: np.ndarray) -> np.ndarray:
        """(6,) cosine between each outward normal and the direction to the camera."""
        dot, dist = self._face_view(cMo)
        return dot / dist

    @cached_property
    def _printed_lines(self) -> list[ModelLine]:
        lines = []
        for k in range(len(self.faces)):
            f = self.faces[k]
            C = self.face_label_corners(k)
            r, u = f.right / f.width, f.up / f.height
            # bottom, right, top, left sides of the label rectangle; outward directions
            for a, out in zip(range(4), (-u, r, u, -r)):
                lines.append(
                    ModelLine(C[a].copy(), C[(a + 1) % 4].copy(), out, (k,), "printed", -1)
                )
        return lines

    @cached_property
    def _silhouettes(self) -> list[tuple[ModelLine, ModelLine]]:
        """Per box edge ``(i, j, fa, fb)``: its silhouette line when ``fa`` is the visible
        face and when ``fb`` is; ``outward`` is the in-plane direction of the visible face
        pointing across the edge."""
        out = []
        for i, j, fa, fb in self.edges:
            p0, p1 = self.points[i].copy(), self.points[j].copy()
            pair = []
            for k in (fa, fb):
                f = self.faces[k]
                o = 0.5 * (p0 + p1) - f.centre
                o -= f.normal * float(f.normal @ o)
                pair.append(ModelLine(p0, p1, o / np.linalg.norm(o), (fa, fb), "silhouette", +1))
            out.append((pair[0], pair[1]))
        return out

    def tracked_lines(self, cMo: np.ndarray, min_cos: float = 0.2) -> list[ModelLine]:
        """Lines the moving-edge tracker follows from pose ``cMo``.

        Silhouette box edges (one adjacent face visible) and the printed lines of faces seen at
        more than acos(``min_cos``) from grazing. The silhouette ``outward`` is the in-plane
        direction of the visible face pointing across the edge. The same pose pattern gives
        the same line objects (cached), so per-line caches keyed on them hit.
        """
        dot, dist = self._face_view(cMo)
        vis = dot > 0.0
        seen = vis & (dot / dist > min_cos)
        key = (vis.tobytes(), seen.tobytes())
        hit = self._tracked_cache.get(key)
        if hit is None:
            hit = [
                pair[0] if vis[fa] else pair[1]
                for (_, _, fa, fb), pair in zip(self.edges, self._silhouettes)
                if vis[fa] != vis[fb]
            ]
            hit += [line for line in self._printed_lines if seen[line.faces[0]]]
            self._tracked_cache[key] = hit
        return list(hit)

    @cached_property
    def _tracked_cache(self) -> dict[tuple[bytes, bytes], list[ModelLine]]:
        """Visible / well-seen face patterns -> their tracked lines."""
        return {}

    # ------------------------------------------------------------------ appearance
    @cached_property
    def texture_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB cube texture."""
        img = cv2.imread(str(self.texture_path), cv2.IMREAD_COLOR)
        if img is None:
            raise ConfigError(f"box model: cannot read texture {self.texture_path}")
        return np.ascontiguousarray(img[..., ::-1])

    def cell_rect(self, k: int) -> tuple[int, int, int]:
        """(row0, col0, n) pixel rectangle of face ``k``'s cell in the texture."""
        rows, cols = self.texture_gridsize
        idx = self.texture_gridlayout.index(self.faces[k].cell)
        r, c = divmod(idx, cols)
        n = self.texture_rgb.shape[0] // rows
        return r * n, c * n, n

    def face_image(self, k: int, px_per_m: float) -> np.ndarray:
        """Face ``k`` seen upright from outside, (H, W, 3) uint8 RGB at ``px_per_m``.

        Pixel (row i, col j) shows the face point
        ``BL + (j + 0.5)/W right + (1 - (i + 0.5)/H) up``, resampled from the texture cell.
        """
        f = self.faces[k]
        W = max(2, round(f.width * px_per_m))
        H = max(2, round(f.height * px_per_m))
        j, i = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
        P = self.points[f.corners[0]] + j[..., None] * f.right + (1.0 - i[..., None]) * f.up
        s, t = self.cell_coordinates(k, P)
        r0, c0, n = self.cell_rect(k)
        cell = self.texture_rgb[r0 : r0 + n, c0 : c0 + n]
        scale = n / max(W, H)
        if scale > 1.5:
            cell = cv2.GaussianBlur(cell, (0, 0), 0.5 * scale)
        mx = (s * n - 0.5).astype(np.float32)
        my = (t * n - 0.5).astype(np.float32)
        return cv2.remap(cell, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def cell_coordinates(self, k: int, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell coordinates (s, t) in [0, 1] of face points ``P`` (..., 3) [m] of face ``k``."""
        f = self.faces[k]
        d = P - f.cell_origin
        s = d @ f.cell_s / float(f.cell_s @ f.cell_s)
        t = d @ f.cell_t / float(f.cell_t @ f.cell_t)
        return s, t

    def face_homography(self, k: int, px_per_m: float) -> np.ndarray:
        """(3, 3) map from face-plane coordinates (a, b) [m] along (right, up) from the
        bottom-left corner to :meth:`face_image` pixels: ``col = a px_per_m - 0.5``,
        ``row = H - b px_per_m - 0.5``."""
        f = self.faces[k]
        W = max(2, round(f.width * px_per_m))
        H = max(2, round(f.height * px_per_m))
        sx, sy = W / f.width, H / f.height
        return np.array([[sx, 0.0, -0.5], [0.0, -sy, H - 0.5], [0.0, 0.0, 1.0]])
