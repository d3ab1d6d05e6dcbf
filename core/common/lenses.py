"""Rays aimed at the scene's mirrors and glass, for the light they bring from emitters.

A gather point finds an emitter seen in a mirror or through glass (a caustic) only when one
of its cosine rays happens to take that path (specular.py): in the Cornell box with a
mirror ball and a glass ball, a ceiling corner's 1536 rays find the lamp in the mirror
ball about once between them, and one ray that does brings a fifth of the corner's light.
So each point also casts rays spread evenly over the cone its bounding sphere of each
mirror or glass piece fills, and the rays of both kinds that end on an emitter after a
turn are weighted by the balance heuristic over the two: a ray in direction w counts

    (cos / pi) / (K cos / pi + N sum_j [w in cone j] / solid angle j)

of the emitter's radiance, K the cosine rays and N the aimed rays per cone. Directions no
cone holds keep the weight 1 / K they had. The aimed rays bring nothing else: what they
would find off a diffuse surface, the cosine rays find on their own.
"""
import numpy as np

from .topology import components

# mirror and glass pieces with a cone of their own; a scene with more has one cone around them all
MAX_PIECES = 8
# a crease corner aims one ray at each piece for every AIMED_PER_K of its cosine rays, a patch
# side for every AIMED_PER_N of its gather rays: the mirror-and-glass Cornell box's corners at
# medium over seeds 0-3 are 2.03-2.47 % off Cycles with 2 and 4 (4.5-5.2 % with none), 2.23-2.59
# with 2 and 8, 2.41-3.23 with 4 and 4; a core bake (two threads) takes 5.4 s against 2.2 s without
AIMED_PER_K = 2
AIMED_PER_N = 4


class Lenses:
    """The bounding spheres (centre (J, 3), radius (J,)) of the scene's mirror and glass
    pieces (connected triangles of Scene.specular); none for scene None."""

    def __init__(self, scene):
        spec = np.flatnonzero(scene.specular) if scene is not None and scene.specular_count else np.zeros(0, np.int64)
        centres, radii = [], []
        if len(spec):
            label = components(scene.triangles[spec], len(scene.vertices))
            pieces = [spec] if len(np.unique(label)) > MAX_PIECES else [spec[label == k] for k in np.unique(label)]
            for tris in pieces:
                p = scene.vertices[scene.triangles[tris]].reshape(-1, 3)
                c = 0.5 * (p.min(0) + p.max(0))
                centres.append(c)
                radii.append(np.linalg.norm(p - c, axis=1).max() * (1 + 1e-6))
        self.centre = np.array(centres).reshape(-1, 3)
        self.radius = np.array(radii)

    def __len__(self):
        return len(self.radius)

    def cones(self, x):
        """Unit axes (m, J, 3), cosines of the half-angles (m, J) and solid angles (m, J) of
        the cones from points x (m, 3) round each sphere. From inside a sphere (a floor
        under a ball or a large mirror) the cone is empty, cosine 2 and solid angle 0:
        rays spread over every direction would do no better than the cosine rays."""
        to = self.centre[None, :, :] - np.asarray(x, np.float64)[:, None, :]
        dist = np.linalg.norm(to, axis=2)
        axis = to / np.maximum(dist, 1e-300)[..., None]
        inside = dist <= self.radius[None, :]
        sin2 = np.minimum(self.radius[None, :] ** 2 / np.maximum(dist * dist, 1e-300), 1.0)
        cos_a = np.where(inside, 2.0, np.sqrt(1.0 - sin2))
        return axis, cos_a, np.where(inside, 0.0, 2 * np.pi * (1 - cos_a))

    def in_front(self, x, n):
        """(m,) bool: any piece's sphere reaches into the half-space in front of points x
        (m, 3) with normals n (m, 3)."""
        if not len(self):
            return np.zeros(len(x), bool)
        ahead = np.einsum("mjk,mk->mj", self.centre[None, :, :] - np.asarray(x, np.float64)[:, None, :],
                          np.asarray(n, np.float64))
        return (ahead > -self.radius[None, :]).any(1)

    def density(self, x, d):
        """(m,) sum over the cones from x (m, 3) that hold direction d (m, 3) of 1 / solid
        angle: the aimed rays' density in d, per aimed ray of each cone."""
        axis, cos_a, omega = self.cones(x)
        d = np.asarray(d, np.float64)
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        inside = np.einsum("mjk,mk->mj", axis, d) >= cos_a
        return (inside / np.where(inside, omega, 1.0)).sum(1)

    def aimed(self, x, u):
        """Directions (m, J, 3) float64 spread evenly over each cone from points x (m, 3),
        from uniform numbers u (m, J, 2); zero for an empty cone (from inside the sphere)."""
        axis, cos_a, omega = self.cones(x)
        ct = np.where(omega > 0, 1 - u[..., 0] * (1 - cos_a), 1.0)
        st = np.sqrt(np.maximum(1 - ct * ct, 0))
        phi = 2 * np.pi * u[..., 1]
        cx, cy = st * np.cos(phi), st * np.sin(phi)
        # Duff et al.'s branch-free frame round each axis, a component at a time
        ax, ay, az = axis[..., 0], axis[..., 1], axis[..., 2]
        sign = np.copysign(1.0, az)
        a = -1 / (sign + az)
        b = ax * ay * a
        d = np.empty(axis.shape)
        d[..., 0] = cx * (1 + sign * ax * ax * a) + cy * b + ct * ax
        d[..., 1] = cx * (sign * b) + cy * (sign + ay * ay * a) + ct * ay
        d[..., 2] = ct * az - cx * (sign * ax) - cy * ay
        d[omega == 0] = 0
        return d


def balanced(cos, density, K, N):
    """Weights (per unit of the emitter's radiance) of rays that reach an emitter after a
    turn: cos (m,) at the point, density (m,) Lenses.density of their directions, K cosine
    rays and N aimed rays per cone at each point."""
    p_cos = np.maximum(cos, 0) / np.pi
    return p_cos / np.maximum(K * p_cos + N * density, 1e-300)
