"""A tiny ray-casting depth camera for the people-perception tests (no MuJoCo).

The scene lives in the robot's base frame ``b`` (on the floor, x forward, y left, z up).
Primitives: the floor plane z = 0, oriented boxes (table, small box, walls), vertical capsules
(legs, arms), a vertical elliptic cylinder (torso) and a sphere (head). A pinhole depth camera at
``bMc`` (optical frame: z forward, x right, y down) returns the depth along its optical z.

Rays are written ``p(t) = o + t * d`` with ``d = R_bc @ ((u - u0) / px, (v - v0) / py, 1)``, so
the ray parameter ``t`` at a hit *is* the depth along the optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics

# Pepper's CameraDepth: on the head, ~1.15 m above the floor, looking forward and slightly down.
DEPTH_CAMERA_HEIGHT_M = 1.15
DEPTH_CAMERA_PITCH_RAD = math.radians(10.0)


def depth_camera_pose(
    height: float = DEPTH_CAMERA_HEIGHT_M,
    pitch: float = DEPTH_CAMERA_PITCH_RAD,
    x: float = 0.05,
    yaw: float = 0.0,
) -> np.ndarray:
    """``bMc`` of an optical frame at (x, 0, height) pitched down by ``pitch`` [rad]."""
    R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # z_c = x_b, x_c = -y_b
    cp, sp = math.cos(pitch), math.sin(pitch)
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # pitch down about y_b
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    M = np.eye(4)
    M[:3, :3] = Rz @ Ry @ R0
    M[:3, 3] = (x, 0.0, height)
    return M


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Box:
    """Box of half sizes ``half`` (3,), centred at ``centre`` (3,), rotated by ``yaw`` about z."""

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float = 0.0

    def bound(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.centre, float), float(np.linalg.norm(self.half))

    def intersect(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        R = _rot_z(self.yaw)
        ol = (o - np.asarray(self.centre)) @ R  # ray origin in the box frame
        dl = d @ R
        h = np.asarray(self.half)
        tmin = np.full(len(d), -np.inf)
        tmax = np.full(len(d), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(3):  # slab method; fmax/fmin skip the NaN of 0/0
                t1 = (-h[k] - ol[k]) / dl[:, k]
                t2 = (h[k] - ol[k]) / dl[:, k]
                tmin = np.fmax(tmin, np.minimum(t1, t2))
                tmax = np.fmin(tmax, np.maximum(t1, t2))
        hit = (tmax >= tmin) & (tmax > 0)
        t = np.where(tmin > 0, tmin, tmax)
        return np.where(hit, t, np.inf)


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float]
    radius: float

    def bound(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.centre, float), self.radius

    def intersect(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        oc = o - np.asarray(self.centre)
        a = np.einsum("ij,ij->i", d, d)
        b = 2.0 * d @ oc
        c = oc @ oc - self.radius**2
        return _smallest_positive_root(a, b, np.full_like(a, c))


@dataclass(frozen=True)
class VerticalEllipticCylinder:
    """Vertical cylinder with an elliptic section (semi-axes ``a`` along its x, ``b`` along y),
    from ``z0`` to ``z1``, axis at (``x``, ``y``), rotated by ``yaw``; flat caps."""

    x: float
    y: float
    z0: float
    z1: float
    a: float
    b: float
    yaw: float = 0.0

    def bound(self) -> tuple[np.ndarray, float]:
        h = 0.5 * (self.z1 - self.z0)
        return np.array([self.x, self.y, self.z0 + h]), math.hypot(h, max(self.a, self.b))

    def intersect(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        R = _rot_z(self.yaw)
        ol = (o - np.array([self.x, self.y, 0.0])) @ R
        dl = d @ R
        s = np.array([1.0 / self.a, 1.0 / self.b])
        oq = ol[:2] * s
        dq = dl[:, :2] * s
        a = np.einsum("ij,ij->i", dq, dq)
        b = 2.0 * dq @ oq
        c = np.full_like(a, oq @ oq - 1.0)
        t_side = _smallest_positive_root(a, b, c, z_limits=(ol[2], dl[:, 2], self.z0, self.z1))
        t = t_side
        for zc in (self.z0, self.z1):
            with np.errstate(divide="ignore", invalid="ignore"):
                tc = (zc - ol[2]) / dl[:, 2]
            p = oq + tc[:, None] * dq
            inside = (tc > 0) & (np.einsum("ij,ij->i", p, p) <= 1.0)
            t = np.minimum(t, np.where(inside, tc, np.inf))
        return t


@dataclass(frozen=True)
class VerticalCapsule:
    """Capsule of radius ``r`` around the vertical segment (x, y, z0)-(x, y, z1)."""

    x: float
    y: float
    z0: float
    z1: float
    r: float

    def bound(self) -> tuple[np.ndarray, float]:
        h = 0.5 * (self.z1 - self.z0)
        return np.array([self.x, self.y, self.z0 + h]), h + self.r

    def intersect(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        body = VerticalEllipticCylinder(self.x, self.y, self.z0, self.z1, self.r, self.r)
        t = body.intersect(o, d)
        for z in (self.z0, self.z1):
            t = np.minimum(t, Sphere((self.x, self.y, z), self.r).intersect(o, d))
        return t


def _smallest_positive_root(a, b, c, z_limits=None) -> np.ndarray:
    """Smallest t > 0 with a t^2 + b t + c = 0 (inf if none); optional z range on o_z + t d_z."""
    disc = b * b - 4.0 * a * c
    ok = (disc >= 0) & (a > 1e-12)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = (-b - sq) / (2.0 * a)
        r2 = (-b + sq) / (2.0 * a)
    out = np.full(a.shape, np.inf)
    for r in (r2, r1):  # r1 <= r2: assigning r1 last keeps the nearest valid root
        good = ok & (r > 1e-9)
        if z_limits is not None:
            oz, dz, z0, z1 = z_limits
            z = oz + r * dz
            good &= (z >= z0) & (z <= z1)
        out = np.where(good & (r < out), r, out)
    return out


def person_primitives(x: float, y: float, yaw: float = 0.0, height: float = 1.70) -> list:
    """A ~1.70 m person standing at (x, y) facing ``yaw``: legs, torso, arms, head.

    The body axis (the position to estimate) is the vertical line through (x, y).
    Torso 0.38 m wide, 0.24 m deep (elliptic section), shoulders at 0.82 * height.
    """
    k = height / 1.70
    c, s = math.cos(yaw), math.sin(yaw)

    def at(lateral: float) -> tuple[float, float]:  # point ``lateral`` to the person's left
        return x - s * lateral, y + c * lateral

    parts: list = []
    for side in (-1.0, 1.0):
        lx, ly = at(0.10 * side)
        parts.append(VerticalCapsule(lx, ly, 0.07, 0.85 * k, 0.07))  # legs
        ax, ay = at(0.245 * side)
        parts.append(VerticalCapsule(ax, ay, 0.80 * k, 1.36 * k, 0.045))  # arms
    parts.append(VerticalEllipticCylinder(x, y, 0.85 * k, 1.42 * k, 0.12, 0.19, yaw))  # torso
    parts.append(VerticalCapsule(x, y, 1.42 * k, 1.50 * k, 0.05))  # neck
    parts.append(Sphere((x, y, height - 0.11), 0.11))  # head; top at ``height``
    return parts


def table_primitives(
    x: float = 1.6, y: float = -0.6, height: float = 0.65, with_box: bool = True
) -> list:
    """Table 0.8 x 0.6 m, top at ``height``, four legs; the 0.045 x 0.045 x 0.1 m box on it."""
    parts: list = [Box((x, y, height - 0.02), (0.4, 0.3, 0.02))]
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            parts.append(
                Box(
                    (x + 0.36 * sx, y + 0.26 * sy, (height - 0.04) / 2),
                    (0.02, 0.02, (height - 0.04) / 2),
                )
            )
    if with_box:
        parts.append(Box((x - 0.2, y + 0.05, height + 0.05), (0.0225, 0.0225, 0.05)))
    return parts


def room_primitives(front_x: float = 5.5, side_y: float = 3.0, height: float = 2.6) -> list:
    """Walls: one in front at ``front_x`` and one on each side at +-``side_y``; 0.1 m thick."""
    return [
        Box((front_x + 0.05, 0.0, height / 2), (0.05, side_y + 0.1, height / 2)),
        Box((front_x / 2, side_y + 0.05, height / 2), (front_x / 2 + 2.0, 0.05, height / 2)),
        Box((front_x / 2, -side_y - 0.05, height / 2), (front_x / 2 + 2.0, 0.05, height / 2)),
    ]


def render_depth(
    primitives: list,
    bMc: np.ndarray,
    intrinsics: CameraIntrinsics | None = None,
    rng: np.random.Generator | None = None,
    noise: bool = True,
    dropout: float = 0.01,
    max_range: float = 8.0,
    min_range: float = 0.4,
    floor: bool = True,
) -> np.ndarray:
    """Depth image (H, W) float32 [m] along the optical z; 0 where nothing is within range.

    Noise (when ``rng`` is given and ``noise``): Gaussian along the ray with the structured-light
    model ``sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2`` [m], and a fraction ``dropout`` of pixels
    returning nothing (0).
    """
    K = intrinsics or CameraIntrinsics()
    vs, us = np.mgrid[0 : K.height, 0 : K.width]
    d_c = np.stack([(us.ravel() - K.u0) / K.px, (vs.ravel() - K.v0) / K.py, np.ones(us.size)], 1)
    R, o = bMc[:3, :3], bMc[:3, 3].astype(float)
    d = d_c @ R.T
    t = np.full(len(d), np.inf)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = -o[2] / d[:, 2]
        t = np.where((d[:, 2] < 0) & (tf > 0), tf, t)
    d_unit = d / np.linalg.norm(d, axis=1, keepdims=True)
    for prim in primitives:
        centre, radius = prim.bound()
        oc = centre - o
        miss2 = oc @ oc - (d_unit @ oc) ** 2  # squared distance of the centre from each ray
        near = np.flatnonzero(miss2 <= radius**2 * 1.0001)
        if near.size:
            t[near] = np.minimum(t[near], prim.intersect(o, d[near]))
    z = t  # the ray parameter is the optical depth (d_c has unit z)
    if rng is not None and noise:
        finite = np.isfinite(z)
        sigma = 0.0012 + 0.0019 * (np.where(finite, z, 0.0) - 0.4) ** 2
        z = np.where(finite, z + rng.normal(size=z.shape) * sigma, z)
        if dropout > 0:
            z = np.where(rng.random(z.shape) < dropout, np.inf, z)
    z = np.where((z >= min_range) & (z <= max_range), z, 0.0)
    return z.reshape(K.height, K.width).astype(np.float32)
