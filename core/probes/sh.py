"""Real L2 spherical harmonics, in the basis and order three.js's SphericalHarmonics3 uses
(and most engines: Ramamoorthi and Hanrahan's constants):

    Y0 = 0.282095            Y1 = 0.488603 y          Y2 = 0.488603 z      Y3 = 0.488603 x
    Y4 = 1.092548 x y        Y5 = 1.092548 y z        Y6 = 0.315392 (3 z^2 - 1)
    Y7 = 1.092548 x z        Y8 = 0.546274 (x^2 - y^2)

A probe holds the incoming radiance's coefficients L_k = int L(w) Y_k(w) dw (9 per colour
channel); the irradiance at a normal n is then E(n) = sum_k A_l(k) L_k Y_k(n), with the
cosine lobe's band factors A_0 = pi, A_1 = 2 pi / 3, A_2 = pi / 4 (what three.js's
LightProbe evaluates).
"""
import numpy as np

BAND = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
COSINE_LOBE = np.array([np.pi, 2 * np.pi / 3, np.pi / 4])[BAND]


def basis(directions):
    """(n, 9) the nine basis functions at unit directions (n, 3)."""
    d = np.asarray(directions, np.float64)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.stack([np.full_like(x, 0.282095), 0.488603 * y, 0.488603 * z, 0.488603 * x,
                     1.092548 * x * y, 1.092548 * y * z, 0.315392 * (3 * z * z - 1),
                     1.092548 * x * z, 0.546274 * (x * x - y * y)], 1)


def irradiance(coefficients, normals):
    """(n, 3) irradiance E at unit normals (n, 3) from radiance coefficients (9, 3), or per
    normal (n, 9, 3)."""
    c = np.asarray(coefficients, np.float64) * COSINE_LOBE[:, None]
    y = basis(normals)
    return y @ c if c.ndim == 2 else np.einsum("nk,nkc->nc", y, c)


def radiance(coefficients, directions):
    """(n, 3) the radiance the coefficients (9, 3) give at unit directions (n, 3)."""
    return basis(directions) @ np.asarray(coefficients, np.float64)


def rotation(matrix):
    """(9, 9) M with coefficients' = M @ coefficients for directions turned by the orthogonal
    3 x 3 matrix (w' = matrix @ w): a rotation keeps each band, so a least-squares fit over
    more directions than coefficients is exact."""
    k = np.arange(64) + 0.5
    z = 1 - 2 * k / len(k)
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    w = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)
    before, after = basis(w), basis(w @ np.asarray(matrix, np.float64).T)
    # after @ M = before: the function's values unchanged at the turned points
    return np.linalg.lstsq(after, before, rcond=None)[0]
