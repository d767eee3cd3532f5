"""A small vectorised ray caster for the synthetic stereo scenes (numpy + OpenCV, no per-pixel Python).

Every pixel of a view casts one ray through its centre (pixel ``(u, v)`` at image
coordinates ``u, v``; principal point at the image centre). Ray directions are
written in the camera frame as ``((u - cx) / f, (v - cy) / f, 1)``, so the ray
parameter ``t`` of a hit **is** the camera depth ``Z``. The ray is intersected
with every primitive (horizontal ground planes, vertical walls, axis-aligned
boxes, vertical cylinders, spheres), the nearest positive hit wins.

Surfaces carry a procedural texture fixed to the surface (world or object
coordinates, so it is identical in both views and moves with its object), sampled
from a periodic multi-octave noise with a mip level chosen from the pixel's
footprint (no aliasing shimmer that would break stereo matching), and Lambert
shading from a fixed sun (view-independent, so left and right agree).

Outputs per view: BGR uint8 image, depth ``Z`` in metres (``NaN`` = sky), object
id (``uint16``, 0 = sky) and the hit point's height above the local ground (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .scene import Box, ObjectInfo, Person, Pole, SceneSpec

SKY, GROUND, GROUND_LOW = 0, 1, 2
"""Fixed object ids: sky, ground, the lowered ground beyond a drop-off."""

_TEX_SIZE = 512
_LEVELS = 7
_SUN = np.array([0.35, 0.8, -0.45]) / np.linalg.norm([0.35, 0.8, -0.45])
_AMBIENT = 0.45


@dataclass
class View:
    """One rendered camera view."""

    image: np.ndarray  # H x W x 3 uint8 BGR
    depth_m: np.ndarray  # H x W float32, camera Z in metres, NaN for sky
    object_id: np.ndarray  # H x W uint16
    height_m: np.ndarray  # H x W float32, height above the local ground, NaN for sky


# --------------------------------------------------------------------------- texture


def _periodic_noise(rng: np.random.Generator, size: int, sigmas: tuple[float, ...]) -> np.ndarray:
    """Sum of Gaussian-filtered white-noise octaves, periodic (filtered in the Fourier domain), in [0, 1]."""
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.fftfreq(size)[None, :]
    f2 = fx**2 + fy**2
    out = np.zeros((size, size), np.float64)
    for s in sigmas:
        spec = np.fft.fft2(rng.standard_normal((size, size)))
        layer = np.real(np.fft.ifft2(spec * np.exp(-2 * (math.pi**2) * (s**2) * f2)))
        out += layer / (layer.std() + 1e-12)
    lo, hi = np.percentile(out, [1, 99])
    return np.clip((out - lo) / (hi - lo), 0, 1).astype(np.float32)


def texture_pyramid(seed: int) -> list[np.ndarray]:
    """Mip levels of the scene texture: level ``k`` has texel size ``2**k`` base texels."""
    rng = np.random.default_rng([seed, 0x7E57])
    tex = _periodic_noise(rng, _TEX_SIZE, (0.7, 1.5, 3.0, 6.0, 14.0, 30.0))
    levels = [tex]
    for _ in range(_LEVELS - 1):
        prev = levels[-1]
        h, w = prev.shape
        levels.append(prev.reshape(h // 2, 2, w // 2, 2).mean(axis=(1, 3)))  # box filter keeps periodicity
    return levels


# --------------------------------------------------------------------------- world


@dataclass
class _Prim:
    kind: str  # plane_y, plane_x, box, cyl, sphere
    oid: int
    params: tuple
    color: np.ndarray
    uv_offset: tuple[float, float]
    origin: np.ndarray  # texture origin (moves with the object)


class World:
    """The renderable form of a :class:`SceneSpec`: object table, colours, texture, poses per frame."""

    def __init__(self, spec: SceneSpec):
        self.spec = spec
        self.rng = np.random.default_rng([spec.seed, 0xC0105])
        self.texture = texture_pyramid(spec.seed)
        objects = [ObjectInfo(SKY, "sky", "sky"), ObjectInfo(GROUND, "ground", "ground")]
        objects.append(ObjectInfo(GROUND_LOW, "ground", "ground_low"))
        self._wall_ids = []
        for _ in spec.walls:
            self._wall_ids.append(len(objects))
            objects.append(ObjectInfo(len(objects), "wall", "wall"))
        self._obstacle_ids = []
        for ob in spec.obstacles:
            self._obstacle_ids.append(len(objects))
            objects.append(ObjectInfo(len(objects), "obstacle", ob.class_name))
        self.distant_id = len(objects)
        objects.append(ObjectInfo(self.distant_id, "obstacle", "distant_box"))
        self.objects = objects
        self.colors = {o.id: self._color(o) for o in objects}
        self.uv_offsets = {o.id: tuple(self.rng.uniform(0, _TEX_SIZE, 2)) for o in objects}
        for ob, oid in zip(spec.obstacles, self._obstacle_ids):
            if ob.color is not None:
                self.colors[oid] = np.array(ob.color, np.float32)
        for w, oid in zip(spec.walls, self._wall_ids):
            if w.color is not None:
                self.colors[oid] = np.array(w.color, np.float32)
        n = spec.n_frames
        self.shake = np.zeros((n, 3))
        shake = spec.nuisances.shake
        if shake is not None:
            srng = np.random.default_rng([spec.seed, 0x5AAE])
            for i in range(n):
                if shake.contains(i, n):
                    self.shake[i] = srng.uniform(-1, 1, 3) * spec.nuisances.shake_deg
        cam = spec.camera
        u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
        self.rays_cam = np.stack([(u - cam.cx) / cam.f, (v - cam.cy) / cam.f, np.ones_like(u)], -1).reshape(-1, 3)
        self.ray_len = np.linalg.norm(self.rays_cam, axis=1)

    def _color(self, o: ObjectInfo) -> np.ndarray:
        if o.kind == "sky":
            return np.array([0.95, 0.85, 0.75], np.float32)
        if o.kind == "ground":
            base = np.array([0.55, 0.6, 0.62]) if o.id == GROUND else np.array([0.4, 0.48, 0.55])
            return base.astype(np.float32)
        return self.rng.uniform(0.35, 1.0, 3).astype(np.float32)

    def info(self, oid: int) -> ObjectInfo:
        return self.objects[oid]

    # ---------------------------------------------------------------- poses

    def camera_pose(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """``(origin, R_wc)`` of the left camera: world position (m) and camera-to-world rotation."""
        cam = self.spec.camera
        t = self.spec.time_of(frame)
        origin = np.array([cam.x_m, cam.height_m, cam.speed_mps * t])
        flip = np.diag([1.0, -1.0, 1.0])  # camera y down -> world Y up
        yaw, pitch, roll = np.radians(self.shake[frame])
        pitch += math.radians(cam.pitch_deg)
        cp, sp = math.cos(pitch), math.sin(pitch)
        rx = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])  # tilts the optical axis down by `pitch`
        cyw, syw = math.cos(yaw), math.sin(yaw)
        ry = np.array([[cyw, 0, syw], [0, 1, 0], [-syw, 0, cyw]])
        cr, sr = math.cos(roll), math.sin(roll)
        rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
        return origin, flip @ rx @ ry @ rz

    def right_origin(self, origin: np.ndarray, rot: np.ndarray) -> np.ndarray:
        return origin + rot @ np.array([self.spec.camera.baseline_m, 0.0, 0.0])

    def obstacle_positions(self, frame: int) -> list[tuple[int, object, tuple[float, float]]]:
        """``(id, obstacle, (x, z))`` of every obstacle at this frame, including the distant box when active."""
        t = self.spec.time_of(frame)
        out = []
        for ob, oid in zip(self.spec.obstacles, self._obstacle_ids):
            out.append((oid, ob, (ob.center[0] + ob.velocity[0] * t, ob.center[1] + ob.velocity[1] * t)))
        dist = self.distant_box(frame)
        if dist is not None:
            out.append((self.distant_id, dist, dist.center))
        return out

    def distant_box(self, frame: int) -> Box | None:
        nz = self.spec.nuisances
        if nz.distant_object is None or not nz.distant_object.contains(frame, self.spec.n_frames):
            return None
        cam = self.spec.camera
        z = cam.speed_mps * self.spec.time_of(frame) + nz.distant_factor * self.spec.rules.range_m + 0.3
        return Box((cam.x_m + 0.1, z), (1.2, 0.6, 1.8), class_name="distant_box")

    def walls(self) -> list[tuple[int, object]]:
        return list(zip(self._wall_ids, self.spec.walls))

    def ground_level(self, z: np.ndarray) -> np.ndarray:
        """Ground height (world Y) at forward position ``z``."""
        drop = self.spec.dropoff
        if drop is None:
            return np.zeros_like(z)
        return np.where(z >= drop.z_m, -drop.depth_m, 0.0)

    def primitives(self, frame: int) -> list[_Prim]:
        prims: list[_Prim] = []
        drop = self.spec.dropoff

        def add(kind: str, oid: int, params: tuple, origin: tuple[float, float, float]) -> None:
            prims.append(_Prim(kind, oid, params, self.colors[oid], self.uv_offsets[oid], np.array(origin, float)))

        # ground: (y, z_min, z_max)
        if drop is None:
            add("plane_y", GROUND, (0.0, -np.inf, np.inf), (0, 0, 0))
        else:
            add("plane_y", GROUND, (0.0, -np.inf, drop.z_m), (0, 0, 0))
            add("plane_y", GROUND_LOW, (-drop.depth_m, drop.z_m, np.inf), (0, 0, 0))
        for oid, w in self.walls():
            add("plane_x", oid, (w.x_m, 0.0, w.height, w.z_range[0], w.z_range[1]), (w.x_m, 0, 0))
        for oid, ob, (x, z) in self.obstacle_positions(frame):
            if isinstance(ob, Box):
                sx, sz, sy = ob.size
                lo = np.array([x - sx / 2, 0.0, z - sz / 2])
                hi = np.array([x + sx / 2, sy, z + sz / 2])
                add("box", oid, (lo, hi), (x, 0, z))
            elif isinstance(ob, Pole):
                add("cyl", oid, (x, z, ob.radius, 0.0, ob.height), (x, 0, z))
            elif isinstance(ob, Person):
                head_r = 0.12 * ob.height / 1.75
                body_h = ob.height - 2 * head_r
                add("cyl", oid, (x, z, ob.radius, 0.0, body_h), (x, 0, z))
                add("sphere", oid, (np.array([x, body_h + head_r, z]), head_r), (x, 0, z))
        return prims


# --------------------------------------------------------------------------- intersections

_EPS = 1e-6


def _hit_plane_y(o: np.ndarray, d: np.ndarray, params: tuple) -> np.ndarray:
    y, zmin, zmax = params
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (y - o[1]) / d[:, 1]
    z = o[2] + t * d[:, 2]
    ok = (t > _EPS) & (z >= zmin) & (z < zmax)
    return np.where(ok, t, np.inf)


def _hit_plane_x(o: np.ndarray, d: np.ndarray, params: tuple) -> np.ndarray:
    x, ymin, ymax, zmin, zmax = params
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x - o[0]) / d[:, 0]
    y = o[1] + t * d[:, 1]
    z = o[2] + t * d[:, 2]
    ok = (t > _EPS) & (y >= ymin) & (y <= ymax) & (z >= zmin) & (z <= zmax)
    return np.where(ok, t, np.inf)


def _hit_box(o: np.ndarray, d: np.ndarray, params: tuple) -> np.ndarray:
    lo, hi = params
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    tmin = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf)
    tmax = np.nan_to_num(np.maximum(t1, t2), nan=np.inf)
    tnear = tmin.max(axis=1)
    tfar = tmax.min(axis=1)
    ok = (tnear <= tfar) & (tnear > _EPS)
    return np.where(ok, tnear, np.inf)


def _hit_cyl(o: np.ndarray, d: np.ndarray, params: tuple) -> np.ndarray:
    cx, cz, r, y0, y1 = params
    ox, oz = o[0] - cx, o[2] - cz
    a = d[:, 0] ** 2 + d[:, 2] ** 2
    b = 2 * (d[:, 0] * ox + d[:, 2] * oz)
    c = ox * ox + oz * oz - r * r
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    y = o[1] + t * d[:, 1]
    side = np.where((disc >= 0) & (t > _EPS) & (y >= y0) & (y <= y1), t, np.inf)
    # top cap (visible when the camera is above it)
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = (y1 - o[1]) / d[:, 1]
    px, pz = ox + tc * d[:, 0], oz + tc * d[:, 2]
    cap = np.where((tc > _EPS) & (px * px + pz * pz <= r * r) & (o[1] > y1), tc, np.inf)
    return np.minimum(side, cap)


def _hit_sphere(o: np.ndarray, d: np.ndarray, params: tuple) -> np.ndarray:
    c, r = params
    oc = o - c
    a = (d * d).sum(1)
    b = 2 * (d[:, 0] * oc[0] + d[:, 1] * oc[1] + d[:, 2] * oc[2])
    cc = oc @ oc - r * r
    disc = b * b - 4 * a * cc
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    return np.where((disc >= 0) & (t > _EPS), t, np.inf)


_HIT = {"plane_y": _hit_plane_y, "plane_x": _hit_plane_x, "box": _hit_box, "cyl": _hit_cyl, "sphere": _hit_sphere}


def _surface(prim: _Prim, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normals and texture coordinates (metres on the surface) of hit points ``p`` on ``prim``."""
    q = p - prim.origin
    n = np.zeros_like(p)
    if prim.kind == "plane_y":
        n[:, 1] = 1
        return n, q[:, 0], q[:, 2]
    if prim.kind == "plane_x":
        n[:, 0] = -np.sign(prim.params[0]) or 1.0
        return n, q[:, 2], q[:, 1]
    if prim.kind == "box":
        lo, hi = prim.params
        # the face is the coordinate closest to a slab boundary
        dist = np.minimum(np.abs(p - lo), np.abs(p - hi))
        axis = dist.argmin(axis=1)
        sign = np.where(np.abs(p - lo)[np.arange(len(p)), axis] < np.abs(p - hi)[np.arange(len(p)), axis], -1.0, 1.0)
        n[np.arange(len(p)), axis] = sign
        u = np.where(axis == 0, q[:, 2], q[:, 0])
        v = np.where(axis == 1, q[:, 2], q[:, 1])
        return n, u, v
    if prim.kind == "cyl":
        cx, cz, r, _y0, y1 = prim.params
        rx, rz = p[:, 0] - cx, p[:, 2] - cz
        top = np.abs(p[:, 1] - y1) < 1e-6
        n[:, 0], n[:, 2] = rx / r, rz / r
        n[top] = (0, 1, 0)
        u = np.where(top, rx, np.arctan2(rx, -rz) * r)
        v = np.where(top, rz, p[:, 1])
        return n, u, v
    c, r = prim.params
    s = (p - c) / r
    n[:] = s
    return n, np.arctan2(s[:, 0], -s[:, 2]) * r, np.arcsin(np.clip(s[:, 1], -1, 1)) * r


def _sample(levels: list[np.ndarray], u: np.ndarray, v: np.ndarray, level: np.ndarray) -> np.ndarray:
    """Bilinear texture lookup (periodic) at texel coordinates ``u, v`` of the chosen mip ``level``."""
    out = np.empty(u.shape, np.float32)
    for k in np.unique(level):
        sel = level == k
        tex = levels[int(k)]
        size = tex.shape[0]
        mu = np.mod(u[sel] / (2**k), size).astype(np.float32)
        mv = np.mod(v[sel] / (2**k), size).astype(np.float32)
        n = mu.size
        w = 4096
        pad = (-n) % w
        mu = np.pad(mu, (0, pad)).reshape(-1, w)
        mv = np.pad(mv, (0, pad)).reshape(-1, w)
        out[sel] = cv2.remap(tex, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP).reshape(-1)[:n]
    return out


def _rotate(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``v @ m.T`` for ``(N, 3)`` vectors, written out (a BLAS call is slow and thread-hungry here)."""
    return np.stack([v[:, 0] * m[i, 0] + v[:, 1] * m[i, 1] + v[:, 2] * m[i, 2] for i in range(m.shape[0])], axis=1)


def _bounds(prim: _Prim) -> tuple[np.ndarray, np.ndarray] | None:
    """World-space bounding box of a finite primitive (``None`` for planes)."""
    if prim.kind == "box":
        return prim.params
    if prim.kind == "cyl":
        cx, cz, r, y0, y1 = prim.params
        return np.array([cx - r, y0, cz - r]), np.array([cx + r, y1, cz + r])
    if prim.kind == "sphere":
        c, r = prim.params
        return c - r, c + r
    return None


def _pixel_subset(prim: _Prim, origin: np.ndarray, rot: np.ndarray, cam, margin: int = 2) -> np.ndarray | None:
    """Flat pixel indices inside the projected bounding box of ``prim`` (``None`` = test every pixel).

    The projection of a convex body in front of the camera lies inside the bounding rectangle of
    its projected bounding-box corners, so rays outside it cannot hit.
    """
    b = _bounds(prim)
    if b is None:
        return None
    lo, hi = b
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pc = (corners - origin) @ rot  # world -> camera (rot is camera-to-world)
    if (pc[:, 2] <= 0.05).any():
        return None
    u = cam.f * pc[:, 0] / pc[:, 2] + cam.cx
    v = cam.f * pc[:, 1] / pc[:, 2] + cam.cy
    c0, c1 = max(int(np.floor(u.min())) - margin, 0), min(int(np.ceil(u.max())) + margin, cam.width - 1)
    r0, r1 = max(int(np.floor(v.min())) - margin, 0), min(int(np.ceil(v.max())) + margin, cam.height - 1)
    if c0 > c1 or r0 > r1:
        return np.zeros(0, np.int64)
    rows = np.arange(r0, r1 + 1)
    cols = np.arange(c0, c1 + 1)
    return (rows[:, None] * cam.width + cols[None, :]).ravel()


def render_view(world: World, frame: int, origin: np.ndarray, rot: np.ndarray) -> View:
    """Ray-cast one view from camera ``origin`` with camera-to-world rotation ``rot``."""
    spec = world.spec
    cam = spec.camera
    d = _rotate(world.rays_cam, rot)  # world directions; t along them is camera depth Z
    n_px = d.shape[0]
    prims = world.primitives(frame)
    t = np.full(n_px, np.inf)
    best = np.full(n_px, -1, np.int32)
    subsets = []
    for k, prim in enumerate(prims):
        idx = _pixel_subset(prim, origin, rot, cam)
        subsets.append(idx)
        if idx is None:
            tk = _HIT[prim.kind](origin, d, prim.params)
            upd = tk < t
            t[upd] = tk[upd]
            best[upd] = k
        elif idx.size:
            tk = _HIT[prim.kind](origin, d[idx], prim.params)
            upd = tk < t[idx]
            t[idx[upd]] = tk[upd]
            best[idx[upd]] = k
    ids = np.zeros(n_px, np.uint16)
    height = np.full(n_px, np.nan, np.float32)
    intensity = np.zeros(n_px, np.float32)
    color = np.zeros((n_px, 3), np.float32)
    ray_len = world.ray_len
    for k, prim in enumerate(prims):
        idx = subsets[k]
        sel = np.flatnonzero(best == k) if idx is None else idx[best[idx] == k]
        if not sel.size:
            continue
        dk = d[sel]
        tk = t[sel]
        p = origin + tk[:, None] * dk
        normal, su, sv = _surface(prim, p)
        cos_view = np.abs((normal * dk).sum(1)) / ray_len[sel]
        footprint = tk * ray_len[sel] / cam.f / np.sqrt(np.maximum(cos_view, 0.03))
        level = np.clip(np.round(np.log2(np.maximum(footprint / spec.texel_m, 1e-6))), 0, _LEVELS - 1)
        tu = su / spec.texel_m + prim.uv_offset[0]
        tv = sv / spec.texel_m + prim.uv_offset[1]
        tex = _sample(world.texture, tu, tv, level.astype(np.int32))
        shade = _AMBIENT + (1 - _AMBIENT) * np.clip(_rotate(normal, _SUN[None, :])[:, 0], 0, 1)
        intensity[sel] = shade * (0.2 + 0.8 * tex)
        color[sel] = prim.color
        ids[sel] = prim.oid
        height[sel] = p[:, 1] - world.ground_level(p[:, 2])
    # sky: a smooth gradient, no depth
    sky = best < 0
    if sky.any():
        elev = np.clip(d[sky, 1] / ray_len[sky], 0, 1)
        intensity[sky] = 0.75 + 0.2 * elev
        color[sky] = world.colors[SKY]
    img = np.clip(color * intensity[:, None] * 255.0 + 0.5, 0, 255).astype(np.uint8)
    depth = np.where(best >= 0, t, np.nan).astype(np.float32)
    shape = (cam.height, cam.width)
    return View(img.reshape(*shape, 3), depth.reshape(shape), ids.reshape(shape), height.reshape(shape))


def render_stereo(world: World, frame: int) -> tuple[View, View]:
    """Left and right views of one frame (a rectified pair: same rotation, right shifted by the baseline)."""
    origin, rot = world.camera_pose(frame)
    left = render_view(world, frame, origin, rot)
    right = render_view(world, frame, world.right_origin(origin, rot), rot)
    return left, right
