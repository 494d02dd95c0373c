"""People detection from the depth camera (our stand-in for NAOqi's ALPeoplePerception).

Thesis appendix A.5.2: Pepper's people perception finds human-sized blobs in the 3-D sensor and
reports their position relative to the robot. We build the same from one depth image:

1. **Back-projection.** A pixel (u, v) with depth Z (metres along the optical z) is the point
   ``p_c = Z * ((u - u0) / px, (v - v0) / py, 1)`` in the depth camera's optical frame ``c``
   (z forward, x right, y down), and ``p_b = bMc @ p_c`` in the base frame ``b``
   (on the floor, x forward, y left, z up). Here ``c`` names the *depth* camera's optical frame.
2. **Floor, table and ceiling removal by height.** Only points in the *body band*
   ``band_min_m <= z_b <= band_max_m`` are kept. The band starts above the floor, the table top
   (0.60-0.75 m) and the box on it (+0.10 m) and below a standing person's hips, so neither the
   floor nor the furniture can form a cluster; the person's torso, arms and head remain.
3. **Clustering on the ground plane.** The kept points are binned into a 2-D occupancy grid
   of ``cell_m`` cells over (x_b, y_b); 8-connected components of occupied cells are clusters.
4. **Human-likeness.** A cluster is a person when its top (robust maximum height) is within
   ``[min_top_m, max_top_m]`` (1.0-2.1 m above the floor), its footprint's major extent
   (along its principal axis) is within ``[min_width_m, max_width_m]`` (0.25-0.9 m), it has
   enough points, its footprint's minor extent is between ``min_depth_extent_m`` and
   ``max_depth_extent_m`` (a body is neither a plane -- a wall end, a screen -- nor a slab),
   and it does not touch the left or right image border (a cut-off blob -- a
   person half out of view, or a wall running out of the image -- has no trustworthy size or
   centre; ALPeoplePerception likewise reports a person only once fully seen), nor is it seen
   through a gap: when, on most of its image rows, the pixels just beyond *both* its left and its
   right edge are nearer by ``occlusion_gap_m``, it is background showing between nearer things
   (the wall between a person's arm and torso, or between two people).
5. **Body centre.** The depth camera sees only the front surface of a body, so the centroid of
   the visible points lies in front of the body axis by an amount that depends on how the
   person is turned: about 7 cm facing the robot, about 20 cm side-on (then the near arm is in
   front of the torso). The body's horizontal section is modelled as an ellipse of semi-axes
   ``a`` (across the shoulders) and ``c`` (chest depth), seen at an angle ``phi``. In the
   ground-plane frame of the viewing ray (unit ray ``r`` from the camera to the visible
   centroid, unit lateral ``l`` to its left), with ``s = (p - centroid) . l`` the lateral
   coordinate of a visible point:

   * the silhouette's lateral extremes of an ellipse are the ends of a diameter, so their
     midpoint ``s_mid = (s_lo + s_hi) / 2`` is the centre's lateral coordinate (the centroid
     alone is pulled towards the arm that is in view);
   * the projected half-width is ``h = (s_hi - s_lo) / 2 = sqrt(a^2 cos^2 phi + c^2 sin^2 phi)``;
     the half-chord along the ray through the centre is the conjugate semi-diameter
     ``rho = a c / h`` (the area ``pi a c`` equals ``pi h rho``);
   * the front surface over the width is ``rho sqrt(1 - (s/h)^2)`` plus a term odd in ``s``, so
     for points uniform in ``s`` its mean lies ``(pi / 4) rho`` in front of the centre.

   Hence, measuring ``h`` instead of assuming an orientation::

       p = centroid + s_mid l + delta r,    delta = min((pi / 4) a c / h, (pi / 4) a)

   (the cap is the side-on value, ``h = c``; a narrower view is a partly occluded body).
   ``a = 0.24 m``, ``c = 0.115 m`` are adult means (bideltoid breadth ~0.48 m, chest depth
   ~0.23 m; anthropometric tables such as ANSUR II), so ``(pi / 4) a c = 0.0217 m^2``: with
   the arms hanging beside the torso a frontal view measures ``h ~ 0.30 m`` and gets
   ``delta ~ 7 cm``; side-on ``h ~ 0.11 m`` gives ``delta ~ 19 cm``. ``s_lo, s_hi`` are the
   ``extent_percentiles`` of ``s``. On rendered MuJoCo depth (tests/perception/
   test_people_sim_detection.py) the residual is ~1 cm median, <= 6 cm at any orientation
   at 1-4 m.

Failures are reported, never raised: an empty, all-NaN or all-zero frame gives
``status == "invalid_frame"``/``"empty_frame"`` and a reason; a frame without a person gives
``status == "no_person"`` with the rejected clusters and why they were rejected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from perception.errors import PerceptionError


class PeoplePerceptionError(PerceptionError):
    """People detection or tracking was used against its contract (not a bad frame)."""


@dataclass(frozen=True)
class PeopleDetectorConfig:
    """Segmentation and acceptance thresholds (issue #6; thesis appendix A.5.2 for the behaviour).

    Lengths in metres, heights above the floor (z of the base frame, which lies on the floor).
    """

    min_range_m: float = 0.4  # depth sensor's near limit (ASUS Xtion-class sensor on Pepper)
    max_range_m: float = 6.0  # beyond this the depth noise (~0.0019 z^2) exceeds ~7 cm
    band_min_m: float = 0.9  # above table (0.60-0.75 m) + box (0.10 m), below a person's hips
    band_max_m: float = 2.3  # above the tallest accepted person; drops ceiling lamps and such
    cell_m: float = 0.05  # ground-plane grid cell [m]
    merge_cells: int = (
        1  # dilate the grid by this many cells: an arm 5-10 cm off the torso joins it
    )
    pixel_stride: int = 2  # use every n-th row and column of the depth image
    min_points: int = 25  # minimum band points of a person cluster (after the stride)
    min_top_m: float = 1.0  # human-sized: top of the cluster above the floor (issue #6)
    max_top_m: float = 2.1
    min_width_m: float = 0.25  # human-sized: major extent of the footprint (issue #6)
    max_width_m: float = 0.9
    max_depth_extent_m: float = 0.9  # minor extent of the footprint (a body is not a slab)
    min_depth_extent_m: float = 0.04  # ... nor a plane: a screen or wall end has a line footprint
    border_margin_px: int = 2  # a cluster within this many columns of the left/right border is cut
    occlusion_gap_m: float = 0.25  # a neighbour pixel this much nearer is an occluder [m]
    occlusion_px: int = 3  # look this many pixels beyond a cluster's left/right edge [px]
    max_occluded_fraction: float = 0.5  # rows whose edge is occluded, on both sides: a gap sliver
    body_half_width_m: float = 0.24  # a: half bideltoid breadth of an adult (docstring, 5.)
    body_half_depth_m: float = 0.115  # c: half chest depth of an adult (docstring, 5.)
    robot_exclusion_m: float = 0.45  # ignore points within this radius of the base (own arms, box)
    top_percentile: float = 98.0  # robust "maximum" height of a cluster [%]
    extent_percentiles: tuple[float, float] = (1.0, 99.0)  # robust footprint extent [%]

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(f"people detector: need 0 <= min_range_m < max_range_m: {self}")
        if not 0.0 < self.band_min_m < self.band_max_m:
            raise ConfigError(f"people detector: need 0 < band_min_m < band_max_m: {self}")
        if not self.band_min_m < self.min_top_m <= self.max_top_m <= self.band_max_m:
            raise ConfigError(
                "people detector: need band_min_m < min_top_m <= max_top_m <= band_max_m"
            )
        if not 0.0 < self.min_width_m <= self.max_width_m:
            raise ConfigError("people detector: need 0 < min_width_m <= max_width_m")
        if (
            self.cell_m <= 0.0
            or self.pixel_stride < 1
            or self.min_points < 1
            or self.merge_cells < 0
        ):
            raise ConfigError(
                "people detector: cell_m > 0, pixel_stride >= 1, min_points >= 1, merge_cells >= 0"
            )
        if not 0.0 < self.body_half_depth_m <= self.body_half_width_m:
            raise ConfigError("people detector: need 0 < body_half_depth_m <= body_half_width_m")
        if self.robot_exclusion_m < 0.0:
            raise ConfigError("people detector: offsets must be >= 0")
        lo, hi = self.extent_percentiles
        if not (0.0 <= lo < hi <= 100.0 and 50.0 < self.top_percentile <= 100.0):
            raise ConfigError("people detector: bad percentiles")


@dataclass(frozen=True)
class PersonDetection:
    """One person found in one depth frame, in the base frame ``b``.

    ``position_b`` is the estimated body centre on the floor: (x [m], y [m], 0).
    """

    position_b: np.ndarray  # (3,) [m] body centre on the ground plane, z = 0
    surface_b: np.ndarray  # (3,) [m] centroid of the visible points (z = their mean height)
    top_m: float  # [m] robust top of the cluster above the floor (head, or the image top)
    width_m: float  # [m] major extent of the footprint
    depth_m: float  # [m] minor extent of the footprint
    n_points: int  # band points in the cluster (after the pixel stride)
    bbox_uv: tuple[int, int, int, int]  # (u_min, v_min, u_max, v_max) [px] of the band points
    stamp: float  # [s] simulation time of the depth frame

    @property
    def distance_m(self) -> float:
        """Horizontal distance from the base origin to the body centre [m]."""
        return float(math.hypot(self.position_b[0], self.position_b[1]))

    @property
    def bearing_rad(self) -> float:
        """Bearing of the body centre in the base frame, ``atan2(y, x)`` [rad], left positive."""
        return float(math.atan2(self.position_b[1], self.position_b[0]))


@dataclass(frozen=True)
class RejectedCluster:
    """A cluster that was not accepted as a person, and why."""

    centroid_b: np.ndarray  # (2,) [m] footprint centroid (x, y)
    top_m: float
    width_m: float
    n_points: int
    reason: str


@dataclass(frozen=True)
class PeopleDetectionResult:
    """Outcome of one frame. ``status`` is one of ``STATUSES``; ``reason`` explains it."""

    status: str
    reason: str
    detections: tuple[PersonDetection, ...] = ()
    rejected: tuple[RejectedCluster, ...] = ()
    stamp: float = float("nan")
    n_valid_pixels: int = 0

    STATUSES = ("ok", "no_person", "empty_frame", "invalid_frame")

    @property
    def ok(self) -> bool:
        """True when at least one person was detected."""
        return self.status == "ok"


@dataclass
class _Cluster:
    """Working record of one connected component (internal)."""

    xyz: np.ndarray  # (N, 3) [m] base-frame points
    uv: np.ndarray  # (N, 2) [px]
    stats: dict = field(default_factory=dict)


def backproject(depth: np.ndarray, intrinsics: CameraIntrinsics, stride: int = 1) -> tuple:
    """Pixels with a valid depth to optical-frame points.

    ``p_c = Z * ((u - u0) / px, (v - v0) / py, 1)``.

    Returns ``(p_c (N, 3) [m], uv (N, 2) [px] int)``; invalid pixels (0, NaN, inf, < 0) are skipped.
    """
    d = np.asarray(depth)[::stride, ::stride].astype(np.float64)
    vs, us = np.mgrid[0 : depth.shape[0] : stride, 0 : depth.shape[1] : stride]
    valid = np.isfinite(d) & (d > 0.0)
    z = d[valid]
    u = us[valid]
    v = vs[valid]
    p_c = np.stack(
        [z * (u - intrinsics.u0) / intrinsics.px, z * (v - intrinsics.v0) / intrinsics.py, z], 1
    )
    return p_c, np.stack([u, v], 1)


def _frame_problem(depth: np.ndarray, intrinsics: CameraIntrinsics) -> str:
    """Why ``depth`` is not a usable (H, W) depth image for ``intrinsics`` ("" if it is)."""
    if depth.ndim != 2 or depth.size == 0:
        return f"depth image must be (H, W), got shape {depth.shape}"
    if depth.shape != (intrinsics.height, intrinsics.width):
        return (
            f"depth image {depth.shape} does not match the intrinsics "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    return ""


class PeopleDetector:
    """Segment human-sized clusters in a depth frame and estimate each body centre in ``b``.

    Usage::

        detector = PeopleDetector()
        result = detector.detect(frame.depth, frame.intrinsics, bMc, stamp=frame.stamp)
        if result.ok:
            p_b = result.detections[0].position_b
    """

    def __init__(self, config: PeopleDetectorConfig | None = None) -> None:
        self.config = config or PeopleDetectorConfig()

    def detect_frame(self, frame, bMc: np.ndarray) -> PeopleDetectionResult:
        """Detect people in a :class:`core.robot.DepthFrame` (duck-typed: depth, intrinsics,
        stamp), the depth camera's optical frame ``c`` being at ``bMc`` in the base frame."""
        if frame is None:
            return PeopleDetectionResult("empty_frame", "no depth frame has arrived")
        return self.detect(frame.depth, frame.intrinsics, bMc, stamp=frame.stamp)

    def detect(
        self,
        depth: np.ndarray,
        intrinsics: CameraIntrinsics,
        bMc: np.ndarray,
        stamp: float = float("nan"),
    ) -> PeopleDetectionResult:
        """Detect people in one depth image.

        ``depth`` (H, W) [m] along the optical z, 0 (or NaN) where nothing was measured;
        ``bMc`` (4, 4) pose of the depth camera's optical frame in the base frame.
        Detections are sorted by distance, nearest first.
        """
        cfg = self.config
        bMc = np.asarray(bMc, dtype=float)
        if bMc.shape != (4, 4) or not np.all(np.isfinite(bMc)):
            raise PeoplePerceptionError(f"bMc must be a finite (4, 4) pose, got shape {bMc.shape}")
        depth = np.asarray(depth)
        bad = _frame_problem(depth, intrinsics)
        if bad:
            return PeopleDetectionResult("invalid_frame", bad, stamp=stamp)
        p_c, uv = backproject(depth, intrinsics, cfg.pixel_stride)
        in_range = (p_c[:, 2] >= cfg.min_range_m) & (p_c[:, 2] <= cfg.max_range_m)
        n_valid = int(np.count_nonzero(in_range))
        if n_valid == 0:
            finite = np.isfinite(depth)
            why = (
                "depth frame has no finite value"
                if not finite.any()
                else f"no depth return within {cfg.min_range_m}-{cfg.max_range_m} m"
            )
            return PeopleDetectionResult("empty_frame", why, stamp=stamp)
        p_c, uv = p_c[in_range], uv[in_range]
        p_b = p_c @ bMc[:3, :3].T + bMc[:3, 3]

        keep = (p_b[:, 2] >= cfg.band_min_m) & (p_b[:, 2] <= cfg.band_max_m)
        keep &= np.hypot(p_b[:, 0], p_b[:, 1]) >= cfg.robot_exclusion_m
        p_b, uv = p_b[keep], uv[keep]
        if len(p_b) < cfg.min_points:
            return PeopleDetectionResult(
                "no_person",
                f"only {len(p_b)} points in the body band {cfg.band_min_m}-{cfg.band_max_m} m",
                stamp=stamp,
                n_valid_pixels=n_valid,
            )
        detections, rejected = self._examine(p_b, uv, depth, bMc[:2, 3], stamp)
        if detections:
            return PeopleDetectionResult(
                "ok",
                f"{len(detections)} person(s)",
                tuple(detections),
                tuple(rejected),
                stamp,
                n_valid,
            )
        return PeopleDetectionResult(
            "no_person",
            f"{len(rejected)} cluster(s), none human-sized",
            (),
            tuple(rejected),
            stamp,
            n_valid,
        )

    def _examine(
        self, p_b: np.ndarray, uv: np.ndarray, depth: np.ndarray, cam_xy: np.ndarray, stamp: float
    ) -> tuple[list[PersonDetection], list[RejectedCluster]]:
        """Cluster the body-band points ``p_b`` (N, 3) [m] (pixels ``uv``), judge each cluster;
        the human-sized ones become detections (nearest first), the others rejections."""
        detections: list[PersonDetection] = []
        rejected: list[RejectedCluster] = []
        for cluster in self._clusters(p_b, uv):
            verdict = self._judge(cluster, depth)
            xy = cluster.xyz[:, :2]
            centroid = xy.mean(axis=0)
            st = cluster.stats
            if verdict:
                rejected.append(RejectedCluster(centroid, st["top"], st["width"], len(xy), verdict))
                continue
            centre = self._body_centre(xy, cam_xy)
            u_min, v_min = cluster.uv.min(axis=0)
            u_max, v_max = cluster.uv.max(axis=0)
            detections.append(
                PersonDetection(
                    position_b=np.array([centre[0], centre[1], 0.0]),
                    surface_b=np.array([centroid[0], centroid[1], float(cluster.xyz[:, 2].mean())]),
                    top_m=st["top"],
                    width_m=st["width"],
                    depth_m=st["depth"],
                    n_points=len(xy),
                    bbox_uv=(int(u_min), int(v_min), int(u_max), int(v_max)),
                    stamp=stamp,
                )
            )
        detections.sort(key=lambda d: d.distance_m)
        return detections, rejected

    def _body_centre(self, xy: np.ndarray, cam_xy: np.ndarray) -> np.ndarray:
        """Body centre (2,) [m] from the visible points ``xy`` (N, 2) (module docstring, 5.).

        ``p = m + s_mid l + delta r``, ``delta = min(pi a c / (4 h), pi a / 4)``, with ``m`` the
        centroid of ``xy``, ``r`` the unit ray from the camera's ground-plane position
        ``cam_xy`` to ``m``, ``l`` its left normal, ``s_lo, s_hi`` the robust lateral extremes
        of the points along ``l``, ``s_mid`` their midpoint and ``h`` their half distance.
        """
        cfg = self.config
        centroid = xy.mean(axis=0)
        ray = centroid - cam_xy
        norm = float(np.linalg.norm(ray))
        if norm < 1e-9:
            return centroid
        r = ray / norm
        left = np.array([-r[1], r[0]])
        s_lo, s_hi = np.percentile((xy - centroid) @ left, cfg.extent_percentiles)
        half_width = max(0.5 * float(s_hi - s_lo), 1e-6)  # h [m]
        a, c = cfg.body_half_width_m, cfg.body_half_depth_m
        delta = min(math.pi / 4.0 * a * c / half_width, math.pi / 4.0 * a)  # [m]
        return centroid + 0.5 * float(s_lo + s_hi) * left + delta * r

    def _clusters(self, p_b: np.ndarray, uv: np.ndarray) -> list[_Cluster]:
        """8-connected components of the occupied ground-plane cells."""
        cell = self.config.cell_m
        ij = np.floor(p_b[:, :2] / cell).astype(np.int64)
        ij -= ij.min(axis=0) - 1  # one empty cell of margin
        shape = tuple(int(s) for s in ij.max(axis=0) + 2)
        grid = np.zeros(shape, dtype=np.uint8)
        grid[ij[:, 0], ij[:, 1]] = 1
        if self.config.merge_cells > 0:  # bridge gaps of up to ``merge_cells`` empty cells
            k = 2 * self.config.merge_cells + 1
            grid = cv2.dilate(grid, np.ones((k, k), np.uint8))
        n_labels, labels = cv2.connectedComponents(grid, connectivity=8)
        point_label = labels[ij[:, 0], ij[:, 1]]
        order = np.argsort(point_label, kind="stable")
        sorted_labels = point_label[order]
        bounds = np.searchsorted(sorted_labels, np.arange(1, n_labels + 1))
        clusters = []
        for k in range(1, n_labels):
            idx = order[bounds[k - 1] : bounds[k]]
            clusters.append(_Cluster(p_b[idx], uv[idx]))
        return clusters

    def _judge(self, cluster: _Cluster, depth: np.ndarray) -> str:
        """Fill ``cluster.stats``; return "" for a person, else the reason of the rejection."""
        cfg = self.config
        xy = cluster.xyz[:, :2]
        top = float(np.percentile(cluster.xyz[:, 2], cfg.top_percentile))
        width, minor = _footprint_extents(xy, cfg.extent_percentiles)
        cluster.stats = {"top": top, "width": width, "depth": minor}
        n = len(xy)
        if n < cfg.min_points:
            return f"too few points ({n} < {cfg.min_points})"
        u = cluster.uv[:, 0]
        if u.min() <= cfg.border_margin_px or u.max() >= depth.shape[1] - 1 - cfg.border_margin_px:
            return "cut by the image border"
        left, right = self._occluded_fractions(cluster.uv, depth)
        if min(left, right) > cfg.max_occluded_fraction:
            return f"seen through a gap (edges occluded on {left:.0%} / {right:.0%} of rows)"
        if not cfg.min_top_m <= top <= cfg.max_top_m:
            return f"top {top:.2f} m outside {cfg.min_top_m}-{cfg.max_top_m} m"
        if not cfg.min_width_m <= width <= cfg.max_width_m:
            return f"width {width:.2f} m outside {cfg.min_width_m}-{cfg.max_width_m} m"
        if minor > cfg.max_depth_extent_m:
            return f"footprint depth {minor:.2f} m > {cfg.max_depth_extent_m} m"
        if minor < cfg.min_depth_extent_m:
            return f"flat: footprint depth {minor:.3f} m < {cfg.min_depth_extent_m} m"
        return ""

    def _occluded_fractions(self, uv: np.ndarray, depth: np.ndarray) -> tuple[float, float]:
        """Fractions of the cluster's image rows whose left / right edge has a nearer neighbour.

        On each row ``v`` the edge pixel ``(u_edge, v)`` is occluded when one of the
        ``occlusion_px`` pixels beyond it has a valid depth below
        ``depth(u_edge, v) - occlusion_gap_m``.
        """
        cfg = self.config
        w = depth.shape[1]
        rows, inverse = np.unique(uv[:, 1], return_inverse=True)
        u_lo = np.full(len(rows), w, dtype=np.int64)
        u_hi = np.full(len(rows), -1, dtype=np.int64)
        np.minimum.at(u_lo, inverse, uv[:, 0])
        np.maximum.at(u_hi, inverse, uv[:, 0])
        fractions = []
        for edge, step in ((u_lo, -1), (u_hi, 1)):
            own = depth[rows, edge].astype(np.float64)
            occluded = np.zeros(len(rows), dtype=bool)
            for j in range(1, cfg.occlusion_px + 1):
                nb = edge + step * j
                inside = (nb >= 0) & (nb < w)
                z = np.zeros(len(rows))
                z[inside] = depth[rows[inside], nb[inside]]
                occluded |= np.isfinite(z) & (z > 0.0) & (z < own - cfg.occlusion_gap_m)
            fractions.append(float(occluded.mean()))
        return fractions[0], fractions[1]


def _footprint_extents(xy: np.ndarray, percentiles: tuple[float, float]) -> tuple[float, float]:
    """(major, minor) robust extents [m] of a 2-D point set along its principal axes."""
    if len(xy) < 2:
        return 0.0, 0.0
    centred = xy - xy.mean(axis=0)
    cov = centred.T @ centred / len(xy)
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
    lo, hi = percentiles
    ext = []
    for axis in (vecs[:, 1], vecs[:, 0]):
        s = centred @ axis
        a, b = np.percentile(s, [lo, hi])
        ext.append(float(b - a))
    return ext[0], ext[1]
