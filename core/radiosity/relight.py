"""What a relight may change, and the checks that keep it to that.

A bake's transport (form factors, light visibility, the corners' and first bounce's records)
depends on the geometry, the lights' placement and which surfaces emit, never on how bright
anything is or what colour it has (transport.py). So a relight may change every light's
power or strength and colour, the sky, the emission of surfaces that already emitted, the
albedo and the textures; it casts no ray. Anything else (a moved vertex, a light moved,
resized, added or removed, a surface made glass or a mirror, a surface that starts to emit, other
shading normals) changes the rays themselves, and only a bake can follow it.

fingerprint() gives one digest per such part of a scene, so that a kept transport can
tell a scene it fits from one it does not, by name.
"""
from __future__ import annotations

import hashlib
from dataclasses import fields

import numpy as np

# the light fields a relight may change; every other field is the light's placement
LIGHT_VALUES = {"power", "strength", "color"}


class SceneChanged(ValueError):
    """The scene differs from the baked one in what only a bake can follow; reasons (list
    of str) says in what, one item per part."""

    def __init__(self, reasons):
        self.reasons = list(reasons)
        super().__init__("the scene changed since the bake (" + "; ".join(self.reasons) + "): bake again")


def _digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def light_placement(light):
    """A light's type and every field but power, strength and colour, as plain values."""
    out = [type(light).__name__]
    for f in fields(light):
        if f.name not in LIGHT_VALUES:
            v = getattr(light, f.name)
            out.append((f.name, np.asarray(v).tolist() if isinstance(v, np.ndarray) else v))
    return out


def fingerprint(scene) -> dict:
    """{part: digest} of what a relight must find as the bake left it (PART_NAMES); made
    once per scene (a relight's checks, its solve and Live Relight's all ask for it), the
    scene's arrays being read-only to the core."""
    cached = getattr(scene, "_fingerprint", None)
    if cached is None:
        cached = scene._fingerprint = _fingerprint(scene)
    return cached


def _fingerprint(scene):
    return dict(
        geometry=_digest(scene.vertices, scene.triangles),
        glass=_digest(scene.valid, scene.mirror, scene.glass),
        shading=_digest(scene.shading_normal),
        lights=_digest(np.frombuffer(repr([light_placement(l) for l in scene.lights]).encode(), np.uint8)),
        textured=_digest(np.array([len(scene.textures) > 0])),
        # not a part a relight must keep: whether the corners' records' albedo still holds
        colours=_digest(scene.albedo, *[a for t in scene.textures for a in (t.image, t.triangles, t.uv)],
                        np.array([t.srgb for t in scene.textures], bool)),
    )


def values(scene) -> str:
    """One digest of everything a relight follows (albedo, textures, emission, the sky, every
    light's power and colour): equal digests, equal relights."""
    light_values = np.array([np.asarray(l.scale, np.float64) for l in scene.lights]).reshape(-1)
    return _digest(np.frombuffer(fingerprint(scene)["colours"].encode(), np.uint8), scene.emission, scene.sky,
                   light_values)


PART_NAMES = dict(
    geometry="the geometry (vertices, faces or object transforms)",
    glass="which surfaces are mirrors or glass (or how well they reflect and refract) or have no area",
    shading="the shading normals (smooth or flat shading, custom normals)",
    lights="the lights' placement (a light moved, turned, resized, added or removed, or its type changed)",
    textured="whether the scene has albedo textures",
)


def changes(baked: dict, emitter_tris: np.ndarray, scene, now: dict | None = None) -> list[str]:
    """What of scene only a bake can follow, against the baked scene's fingerprint and its
    emitting triangles (Transport.emitter_tris): PART_NAMES' words, and surfaces that emit
    now but did not (their light would reach others through gather rays alone). A surface
    that stops emitting is no change: its emission is a value like any other (though a new
    bake would then sample only the emitters still on). now: scene's fingerprint, if made."""
    now = fingerprint(scene) if now is None else now
    out = [PART_NAMES[k] for k in PART_NAMES if baked.get(k) != now.get(k)]
    if PART_NAMES["geometry"] not in out:
        emitting = np.flatnonzero((scene.emission.max(axis=1) > 0) & scene.valid)
        new = np.setdiff1d(emitting, emitter_tris)
        if len(new):
            out.append(f"{len(new)} triangle(s) emit light that did not at the bake (an emissive material "
                       "added, or an emission strength raised from 0)")
    return out
