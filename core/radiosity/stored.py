"""A bake's transport on disk, so that a later run (the command line's relight) can relight
the scene without casting a ray.

One .npz file (NumPy's zip of arrays, read with allow_pickle off: a file from elsewhere can
hold data, never code): the transport's arrays under "tr/", the form-factor pieces under
"F/", the patches' sub-split, and a JSON header with the format version, the bake's
settings, stats and the fingerprint of the geometry it belongs to (relight.fingerprint).
Written whole or not at all: into a temporary file beside it, then renamed.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict

import numpy as np

from ..cluster.remote_csr import RemoteCSR
from ..common.contact import Contact
from ..common.rays import lift
from . import relight as relight_checks
from .bake import BakeResult, from_transport
from .patches import Patches, split_counts
from .settings import BakeSettings
from .solve import CSR, PiecesCSR
from .transport import Transport

FORMAT = "radiosity-transport"
VERSION = 5
# Transport attributes that are rebuilt from the scene, not stored
REBUILT = {"contact"}
CSR_FIELDS = ("cols", "w", "starts", "rows_present", "unit")  # what a form-factor piece holds (solve.CSR)


class StoredTransportError(ValueError):
    """The file is not a stored transport this version can read."""


def save(result: BakeResult, path: str, extra: dict | None = None, lightmaps=()) -> int:
    """Write result's transport to path (.npz); returns the bytes written. extra: plain
    values a front end wants back with it (read_header()["extra"]); lightmaps: Lightmaps
    baked from result whose kept gather goes along (load_lightmaps reads them back)."""
    tr, patches = result._transport, result._patches
    arrays, plain = {}, {}
    for name, value in vars(tr).items():
        if name in REBUILT:
            continue
        if isinstance(value, np.ndarray):
            arrays[f"tr/{name}"] = value
        elif isinstance(value, PiecesCSR):
            for i, piece in enumerate(value.pieces):
                for field in CSR_FIELDS:
                    arrays[f"F/{i}/{field}"] = getattr(piece, field)
            plain[name] = dict(pieces=len(value.pieces), n=value.n, threads=value.threads)
        elif isinstance(value, RemoteCSR):
            raise ValueError("this bake's form factors stay on the cluster's workers, so its transport cannot be "
                             "saved: bake without a cluster to keep it")
        elif value is None or isinstance(value, (bool, int, float, np.integer, np.floating)):
            plain[name] = value.item() if isinstance(value, np.generic) else value
        else:
            raise TypeError(f"Transport.{name} ({type(value).__name__}) has no stored form: add one to stored.py")
    if patches.sub is not None:
        arrays["patches/sub"] = patches.sub
    kept = []
    for i, lm in enumerate(lightmaps):
        if lm.kept is None:
            raise ValueError(f"lightmap {i} kept no gather records: it cannot be stored for a relight")
        kept.append(_lightmap_arrays(arrays, i, lm))
    header = dict(format=FORMAT, version=VERSION, settings=asdict(result._settings), patch_size=patches.patch_size,
                  lightmaps=kept,
                  stats=_plain_stats(result.stats), fingerprint=result.fingerprint, transport=plain,
                  triangles=len(result._scene.triangles), extra=dict(extra or {}))
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = f"{os.path.abspath(path)}.tmp-{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return os.path.getsize(path)


def _plain_stats(stats):
    out = {}
    for k, v in stats.items():
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, (bool, int, float, str, list, type(None))):
            out[k] = v
    return out


def read_header(path: str) -> dict:
    """The file's JSON header (StoredTransportError if it is not a stored transport)."""
    with _open(path) as data:
        return _header(data, path)


def _open(path):
    if not os.path.isfile(path):
        raise StoredTransportError(f"no stored transport at {path}")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise StoredTransportError(f"{path} is not a stored transport: {exc}") from exc


def _header(data, path):
    try:
        header = json.loads(bytes(data["header"]).decode())
    except (KeyError, ValueError) as exc:
        raise StoredTransportError(f"{path} is not a stored transport (no header)") from exc
    if header.get("format") != FORMAT:
        raise StoredTransportError(f"{path} is not a stored transport")
    if header.get("version") != VERSION:
        raise StoredTransportError(f"{path} was written by another version of Radiosity Baker (format "
                                   f"{header.get('version')}, this one reads {VERSION}): bake again")
    return header


def load(path: str, scene, progress=None, cancel=None) -> BakeResult:
    """The BakeResult of scene from the transport stored at path: solved with scene's light
    values, no ray cast. Raises relight.SceneChanged (a ValueError) naming what of scene
    differs from the geometry the transport was made for."""
    with _open(path) as data:
        header = _header(data, path)
        if header["triangles"] != len(scene.triangles):
            raise relight_checks.SceneChanged([f"the geometry (the stored bake has {header['triangles']} triangles, "
                                               f"the scene {len(scene.triangles)})"])
        fp = header["fingerprint"]
        tr = Transport()
        for name, value in header["transport"].items():
            if isinstance(value, dict) and "pieces" in value:
                pieces = [_piece(data, i, value["n"]) for i in range(value["pieces"])]
                setattr(tr, name, PiecesCSR(pieces, value["n"], value["threads"]))
            else:
                setattr(tr, name, value)
        for key in data.files:
            if key.startswith("tr/"):
                setattr(tr, key[3:], data[key])
        # the emitters are known before the rest: the check needs no more than them
        reasons = relight_checks.changes(fp, tr.emitter_tris, scene)
        if reasons:
            raise relight_checks.SceneChanged(reasons)
        sub = data["patches/sub"] if "patches/sub" in data.files else None
    settings = BakeSettings(**header["settings"])
    size = header["patch_size"]
    patches = Patches(scene, size, split_counts(scene, size), sub)
    tr.contact = Contact(scene, lift(scene))
    return from_transport(scene, patches, tr, settings, header["stats"], fp, progress, cancel)


# a kept lightmap's arrays (gather.KeptLightmap), stored as they are
LIGHTMAP_ARRAYS = ("triangles", "uv", "chart", "ok", "idx", "pressed", "rays_of", "sky", "reach")


def _lightmap_arrays(arrays, i, lm):
    """lm's kept records into arrays under lm/i/; returns its plain values."""
    from ..lightmap.gather import joined_gather
    k, p = lm.kept, f"lm/{i}/"
    g = joined_gather(k.gather)
    for name in LIGHTMAP_ARRAYS:
        arrays[p + name] = getattr(k, name)
    optional = {p + "gather/slope": g.slope, p + "bounce/slope": g.bounce.slope, p + "sky_l1": k.sky_l1,
                p + "free": k.free}
    # a directional lightmap's, and the texels' free shares (older files have none: all free)
    arrays.update({key: a for key, a in optional.items() if a is not None})
    for name in ("texel", "side", "count"):
        arrays[p + "gather/" + name] = getattr(g, name)
    for name in g.bounce._fields[:4]:
        arrays[p + "bounce/" + name] = getattr(g.bounce, name)
    for name, a in g.near._asdict().items():
        if name != "rays" and a is not None:
            arrays[p + "near/" + name] = a
    arrays[p + "direct/light"] = k.direct.light
    for j, a in enumerate(k.direct.records):
        arrays[p + f"direct/records/{j}"] = a
    for j, a in enumerate(k.emitter_hits):
        arrays[p + f"emitter_hits/{j}"] = a
    return dict(width=k.tex.W, height=k.tex.H, padding=k.padding, patches=k.patches, stats=_plain_stats(lm.stats))


def load_lightmaps(path: str, result: BakeResult) -> list:
    """The lightmaps stored with the transport at path, as Lightmaps holding only their kept
    gather and stats (what core.relight_lightmap needs), for result: the transport read
    back (load()), whose scene makes their texels' points again."""
    from ..lightmap.gather import FirstBounce, KeptGather, KeptLightmap, Lightmap, TexelPoints
    from ..lightmap.texels import Texels
    from .direct import DirectSamples
    from .nearfield import NearRecords
    scene = result._scene
    out = []
    with _open(path) as data:
        header = _header(data, path)
        for i, info in enumerate(header.get("lightmaps", [])):
            p = f"lm/{i}/"
            a = {name: data[p + name] for name in LIGHTMAP_ARRAYS}
            W, H = info["width"], info["height"]
            tex = Texels(a["uv"], a["chart"], W, H)
            points = TexelPoints(scene, a["triangles"], tex, a["uv"], W, H, lift(scene))
            def optional(key):
                return data[key] if key in data.files else None
            bounce = FirstBounce(*(data[p + "bounce/" + f] for f in FirstBounce._fields[:4]),
                                 optional(p + "bounce/slope"))
            near = NearRecords(rays=0, **{f: optional(p + "near/" + f) for f in NearRecords._fields if f != "rays"})
            gather = KeptGather(*(data[p + "gather/" + f] for f in ("texel", "side", "count")), bounce,
                                optional(p + "gather/slope"), near)
            n = len(a["idx"])
            direct = DirectSamples(data[p + "direct/light"], tuple(data[p + f"direct/records/{j}"] for j in range(3)),
                                   0, np.zeros(n, bool), np.zeros(n, bool))
            hits = tuple(data[p + f"emitter_hits/{j}"] for j in range(3))
            lm = Lightmap()
            lm.kept = KeptLightmap(tex, points, a["ok"], a["idx"], a["pressed"], (gather,), a["rays_of"], a["sky"],
                                   a["reach"], direct, hits, info["padding"], header["fingerprint"], info["patches"],
                                   a["triangles"], a["uv"], a["chart"], optional(p + "sky_l1"), optional(p + "free"))
            lm.stats = info["stats"]
            out.append(lm)
    return out


def _piece(data, i, n):
    return CSR.from_arrays(*(data[f"F/{i}/{field}"] for field in CSR_FIELDS), n)
