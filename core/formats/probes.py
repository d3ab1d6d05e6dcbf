"""probes.json and probes.bin: baked light probes for engines (docs/PROBES.md).

The files are in the .glb's frame (glTF: Y up, right-handed; Blender's exporter turns its
Z-up (x, y, z) into (x, z, -y)), so a client places the probes in the scene it loaded and
evaluates them with the normals it has.
"""
import json

import numpy as np

from ..probes import sh

TO_GLTF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def probe_files(positions, coefficients, inside, grids, units="W m^-2 sr^-1"):
    """(probes.json text, probes.bin bytes) for probes at positions (N, 3) with radiance
    coefficients (N, 9, 3) and inside flags (N,), all in Blender's frame; grids: a list of
    dicts (name, kind, first, count, resolution, ...) that say which probes came from where."""
    x = np.asarray(positions, np.float64).reshape(-1, 3)
    c = np.asarray(coefficients, np.float64).reshape(-1, 9, 3)
    flags = np.asarray(inside, bool).reshape(-1)
    n = len(x)
    if c.shape[0] != n or flags.shape[0] != n:
        raise ValueError(f"probe arrays disagree: {n} positions, {c.shape[0]} coefficient sets, {len(flags)} flags")
    turn = sh.rotation(TO_GLTF)
    xg = (x @ TO_GLTF.T).astype("<f4")
    cg = np.einsum("jk,nkc->njc", turn, c).astype("<f4")
    binary = xg.tobytes() + cg.tobytes() + flags.astype(np.uint8).tobytes()
    manifest = dict(
        generator="Radiosity Baker", version=1, count=n,
        frame="the scene.glb's: glTF, Y up, right-handed, in its units",
        units=units,
        binary=dict(file="probes.bin", byte_length=len(binary),
                    layout=[dict(name="positions", type="float32", shape=[n, 3], byte_offset=0),
                            dict(name="sh", type="float32", shape=[n, 9, 3], byte_offset=12 * n,
                                 order="probe, coefficient, channel (r, g, b)"),
                            dict(name="inside", type="uint8", shape=[n], byte_offset=12 * n + 108 * n)],
                    endianness="little"),
        sh=dict(kind="L2 real spherical harmonics of the incoming radiance: L_k = integral of L(w) Y_k(w) dw",
                basis=["0.282095", "0.488603 y", "0.488603 z", "0.488603 x", "1.092548 x y", "1.092548 y z",
                       "0.315392 (3 z^2 - 1)", "1.092548 x z", "0.546274 (x^2 - y^2)"],
                irradiance="E(n) = sum_k A_k L_k Y_k(n), A = pi (k = 0), 2 pi / 3 (k = 1..3), pi / 4 (k = 4..8); "
                           "a Lambertian surface of albedo a sends a E(n) / pi",
                three_js="new THREE.LightProbe(sh) with sh.coefficients[k] = (L_k r, g, b): three.js evaluates "
                         "exactly this"),
        inside="1 where the probe stands inside geometry (more than a quarter of its rays met back faces): "
               "its light is not valid; skip it or move it out",
        grids=list(grids))
    return json.dumps(manifest, indent=1), binary


def read_probe_files(manifest_text, binary):
    """(positions (N, 3), coefficients (N, 9, 3), inside (N,)) in the glTF frame, from the
    two files' contents."""
    n = json.loads(manifest_text)["count"]
    b = memoryview(binary)
    x = np.frombuffer(b, "<f4", 3 * n, 0).reshape(n, 3)
    c = np.frombuffer(b, "<f4", 27 * n, 12 * n).reshape(n, 9, 3)
    inside = np.frombuffer(b, np.uint8, n, 120 * n).astype(bool)
    return x.astype(np.float64), c.astype(np.float64), inside
