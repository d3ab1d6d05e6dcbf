"""Light objects in Cycles' units, and how each is sampled from a shading point.

Every sampler returns, for points x with normals n, one sample per point:
  g    - incident light E/pi this sample contributes, per unit of the light's power
         (or strength) and for a white colour; the caller multiplies by power x colour
  tgt  - the point a shadow ray must reach (None: a direction to infinity)
  dir  - the unit direction from x towards the sample
  dist - the distance to the sample (inf for the sun)
Light objects are not geometry: they cast no shadow and are never hit by a ray.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..common.warps import tangents

INV_PI = 1.0 / np.pi
# what sample() returns: (g, tgt, dir, dist) as the module docstring says
Sample = tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]


def _vec(v, name):
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be three finite numbers, got {v!r}")
    return a


def _colour(c):
    a = _vec(c, "color")
    if np.any(a < 0):
        raise ValueError(f"light color must not be negative, got {c!r}")
    return a


def _nonneg(x, name):
    x = float(x)
    if not np.isfinite(x) or x < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {x!r}")
    return x


def _unit(v, name):
    a = _vec(v, name)
    n = np.linalg.norm(a)
    if n == 0:
        raise ValueError(f"{name} must not be the zero vector")
    return a / n


def _towards(x, n, p, r, u):
    """Distance to p, and direction, distance, target and cosine at x towards p jittered over a
    disc of radius r facing x.
    Worked a component at a time (on (m, 3) arrays NumPy's inner loops would run 3 long): the
    same frame as warps.tangents, in a third of the time."""
    x = np.asarray(x, np.float64)
    dx, dy, dz = p[0] - x[:, 0], p[1] - x[:, 1], p[2] - x[:, 2]
    dist0 = np.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1 / np.maximum(dist0, 1e-30)
    wx, wy, wz = dx * inv, dy * inv, dz * inv
    tx, ty, tz = np.full(len(x), p[0]), np.full(len(x), p[1]), np.full(len(x), p[2])
    if r > 0:
        # t = w x a / |w x a| with a = x, or y where w is close to x; b = w x t
        near_x = np.abs(wx) > 0.9
        ax, ay, az = np.where(near_x, 0.0, 1.0), near_x.astype(np.float64), 0.0
        cx, cy, cz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
        k = 1 / np.sqrt(cx * cx + cy * cy + cz * cz)
        cx, cy, cz = cx * k, cy * k, cz * k
        bx, by, bz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        rad = r * np.sqrt(u[:, 0])
        phi = 2 * np.pi * u[:, 1]
        rc, rs = rad * np.cos(phi), rad * np.sin(phi)
        tx += rc * cx + rs * bx
        ty += rc * cy + rs * by
        tz += rc * cz + rs * bz
        dx, dy, dz = tx - x[:, 0], ty - x[:, 1], tz - x[:, 2]
        dist = np.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1 / np.maximum(dist, 1e-30)
        ex, ey, ez = dx * inv, dy * inv, dz * inv
    else:
        dist, ex, ey, ez = dist0, wx, wy, wz
    n = np.asarray(n)
    cos = n[:, 0] * ex + n[:, 1] * ey + n[:, 2] * ez
    return dist0, np.stack([ex, ey, ez], 1), dist, np.stack([tx, ty, tz], 1), cos


def _point_fields(light, position, power, color, radius, soft_falloff):
    """The checked fields point and spot lights share (they are frozen dataclasses)."""
    object.__setattr__(light, "position", _vec(position, "position"))
    object.__setattr__(light, "power", _nonneg(power, "power"))
    object.__setattr__(light, "color", _colour(color))
    object.__setattr__(light, "radius", _nonneg(radius, "radius"))
    object.__setattr__(light, "soft_falloff", bool(soft_falloff))


@dataclass(frozen=True, init=False)
class PointLight:
    """Blender point light: intensity P/(4 pi) W/sr; radius softens shadows (and, with
    soft_falloff, the falloff: E = P cos / (4 pi (d^2 + r^2)))."""
    position: np.ndarray
    power: float
    color: np.ndarray
    radius: float
    soft_falloff: bool

    def __init__(self, position: ArrayLike, power: float, color: ArrayLike = (1, 1, 1), radius: float = 0.0,
                 soft_falloff: bool = True):
        _point_fields(self, position, power, color, radius, soft_falloff)

    @property
    def scale(self) -> np.ndarray:
        return self.power * self.color

    def sample(self, x: np.ndarray, n: np.ndarray, u: np.ndarray) -> Sample:
        d0, dirs, dist, tgt, cos = _towards(x, n, self.position, self.radius, u)
        r2 = self.radius ** 2 if self.soft_falloff else 0.0
        g = np.maximum(cos, 0) / (4 * np.pi * np.pi * (d0 ** 2 + r2))
        return g, tgt, dirs, dist


@dataclass(frozen=True, init=False)
class SpotLight:
    """Blender spot: a point light masked by a cone of full angle spot_size; the cone does not
    concentrate power. The mask is Cycles' smoothstep((t - cos h) / ((1 - cos h) blend)), with
    t taken along the way from the sampled point of the light's sphere to the lit point (as
    Cycles 4 and later take it), so that a radius softens the cone's edge as well."""
    position: np.ndarray
    direction: np.ndarray
    power: float
    spot_size: float
    spot_blend: float
    color: np.ndarray
    radius: float
    soft_falloff: bool

    def __init__(self, position: ArrayLike, direction: ArrayLike, power: float, spot_size: float,
                 spot_blend: float = 0.0, color: ArrayLike = (1, 1, 1), radius: float = 0.0, soft_falloff: bool = True):
        _point_fields(self, position, power, color, radius, soft_falloff)
        object.__setattr__(self, "direction", _unit(direction, "direction"))
        size = float(spot_size)
        if not (0 < size <= np.pi):
            raise ValueError(f"spot_size is the cone's full angle in radians, in (0, pi]; got {spot_size!r}")
        object.__setattr__(self, "spot_size", size)
        blend = float(spot_blend)
        if not (0 <= blend <= 1):
            raise ValueError(f"spot_blend must lie in [0, 1], got {spot_blend!r}")
        object.__setattr__(self, "spot_blend", blend)

    @property
    def scale(self) -> np.ndarray:
        return self.power * self.color

    def mask(self, w_from_light: np.ndarray) -> np.ndarray:
        t = w_from_light @ self.direction
        cos_h = np.cos(self.spot_size / 2)
        if self.spot_blend <= 0:
            return (t > cos_h).astype(np.float64)
        f = np.clip((t - cos_h) / ((1 - cos_h) * self.spot_blend), 0, 1)
        return f * f * (3 - 2 * f)

    def sample(self, x: np.ndarray, n: np.ndarray, u: np.ndarray) -> Sample:
        d0, dirs, dist, tgt, cos = _towards(x, n, self.position, self.radius, u)
        r2 = self.radius ** 2 if self.soft_falloff else 0.0
        g = np.maximum(cos, 0) * self.mask(-dirs) / (4 * np.pi * np.pi * (d0 ** 2 + r2))
        return g, tgt, dirs, dist


@dataclass(frozen=True, init=False)
class AreaLight:
    """One-sided Lambertian emitter spanned by the full edge vectors u_axis, v_axis (for a
    disk or ellipse: its diameters). Shines towards u x v. Radiance P / (pi A) when
    normalize is on, else P / pi."""
    center: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    power: float
    shape: str
    normalize: bool
    color: np.ndarray

    def __init__(self, center: ArrayLike, u_axis: ArrayLike, v_axis: ArrayLike, power: float, shape: str = "RECTANGLE",
                 normalize: bool = True, color: ArrayLike = (1, 1, 1)):
        object.__setattr__(self, "center", _vec(center, "center"))
        u, v = _vec(u_axis, "u_axis"), _vec(v_axis, "v_axis")
        if np.linalg.norm(np.cross(u, v)) == 0:
            raise ValueError("an area light's u_axis and v_axis must span a surface")
        object.__setattr__(self, "u_axis", u)
        object.__setattr__(self, "v_axis", v)
        object.__setattr__(self, "power", _nonneg(power, "power"))
        shape = str(shape).upper()
        if shape in ("SQUARE",):
            shape = "RECTANGLE"
        if shape == "ELLIPSE":
            shape = "DISK"
        if shape not in ("RECTANGLE", "DISK"):
            raise ValueError(f"area light shape must be RECTANGLE or DISK, got {shape!r}")
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "normalize", bool(normalize))
        object.__setattr__(self, "color", _colour(color))

    @property
    def normal(self) -> np.ndarray:
        c = np.cross(self.u_axis, self.v_axis)
        return c / np.linalg.norm(c)

    @property
    def area(self) -> float:
        a = np.linalg.norm(np.cross(self.u_axis, self.v_axis))
        return a * np.pi / 4 if self.shape == "DISK" else a

    @property
    def radiance_per_power(self) -> float:
        return 1.0 / (np.pi * self.area) if self.normalize else 1.0 / np.pi

    @property
    def scale(self) -> np.ndarray:
        return self.power * self.color

    def sample(self, x: np.ndarray, n: np.ndarray, u: np.ndarray) -> Sample:
        if self.shape == "DISK":
            rad = 0.5 * np.sqrt(u[:, 0])
            phi = 2 * np.pi * u[:, 1]
            a, b = rad * np.cos(phi), rad * np.sin(phi)
        else:
            a, b = u[:, 0] - 0.5, u[:, 1] - 0.5
        # a component at a time, as _towards
        x = np.asarray(x, np.float64)
        c, ua, va, nl = self.center, self.u_axis, self.v_axis, self.normal
        y = [c[k] + a * ua[k] + b * va[k] for k in range(3)]
        d = [y[k] - x[:, k] for k in range(3)]
        dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        dist = np.sqrt(dist2)
        inv = 1 / np.maximum(dist, 1e-30)
        e = [d[k] * inv for k in range(3)]
        n = np.asarray(n)
        cos_x = np.maximum(n[:, 0] * e[0] + n[:, 1] * e[1] + n[:, 2] * e[2], 0)
        cos_l = np.maximum(-(e[0] * nl[0] + e[1] * nl[1] + e[2] * nl[2]), 0)
        # E = L cos_x cos_l A / d^2 for one uniform sample on the light; g is E/pi per watt.
        g = self.radiance_per_power * cos_x * cos_l * self.area / np.maximum(dist2, 1e-30) * INV_PI
        return g, np.stack(y, 1), np.stack(e, 1), dist


@dataclass(frozen=True, init=False)
class SunLight:
    """Distant light: irradiance `strength` at normal incidence, travelling along `direction`;
    angle is the sun's angular diameter (soft shadows only, the irradiance stays the same)."""
    direction: np.ndarray
    strength: float
    color: np.ndarray
    angle: float

    def __init__(self, direction: ArrayLike, strength: float, color: ArrayLike = (1, 1, 1), angle: float = 0.0):
        object.__setattr__(self, "direction", _unit(direction, "direction"))
        object.__setattr__(self, "strength", _nonneg(strength, "strength"))
        object.__setattr__(self, "color", _colour(color))
        a = float(angle)
        if not (0 <= a < np.pi):
            raise ValueError(f"sun angle is an angular diameter in radians in [0, pi), got {angle!r}")
        object.__setattr__(self, "angle", a)

    @property
    def power(self) -> float:
        return self.strength

    @property
    def scale(self) -> np.ndarray:
        return self.strength * self.color

    def sample(self, x: np.ndarray, n: np.ndarray, u: np.ndarray) -> Sample:
        w = np.broadcast_to(-self.direction, x.shape).copy()
        if self.angle > 0:
            t, b = tangents(w[:1])
            cos_max = np.cos(self.angle / 2)
            c = 1 - u[:, 0] * (1 - cos_max)
            s = np.sqrt(np.maximum(0, 1 - c * c))
            phi = 2 * np.pi * u[:, 1]
            w = c[:, None] * w + (s * np.cos(phi))[:, None] * t + (s * np.sin(phi))[:, None] * b
        cos_x = np.einsum("ij,ij->i", n, w)
        # Cycles keeps E = S cos(theta) of the central direction whatever the angle
        cos_c = np.maximum(n @ -self.direction, 0)
        g = np.where(cos_x > 0, cos_c, 0) * INV_PI
        return g, None, w, np.full(len(x), np.inf)


LIGHT_TYPES = (PointLight, SpotLight, AreaLight, SunLight)
Light = PointLight | SpotLight | AreaLight | SunLight
