"""Export the baked lightmaps for game engines: per atlas an OpenEXR (float, linear), a
Radiance HDR and an 8-bit PNG (RGBM or tone-mapped sRGB), lightmaps.json saying which
object reads which image through which UV channel, and a glTF binary of the scene written
by Blender's own exporter, whose materials reference the lightmap through MOZ_lightmap;
and the scene's light probes, if a bake left any (probes.json, probes.bin).

Every file is first written into a temporary folder beside the target; only when all of
them are complete are they moved in, so a failure leaves no half-written set.
"""
import json
import os
import shutil
import tempfile

import bpy
import numpy as np

from ...core.formats import images
from .. import probes as scene_probes
from ..extract import LIGHTMAP_UV
from . import gltf
from .write import DIRECTIONAL, L1_AXES, MARK, dominant_image, l1_images


def baked_lightmaps():
    """[(image, info dict)] of the lightmaps this extension made."""
    out = []
    for image in bpy.data.images:
        if image.get(MARK) and not image.get(DIRECTIONAL):  # L1 images go with their lightmap
            out.append((image, json.loads(image.get("radiosity_info", "{}"))))
    return out


def _pixels(image, channels=3):
    w, h = image.size
    px = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(px)
    return px.reshape(h, w, 4)[..., :channels]


def _uv_rect(mesh):
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers[LIGHTMAP_UV].uv.foreach_get("vector", uv)
    uv = uv.reshape(-1, 2)
    return uv.min(0).tolist(), uv.max(0).tolist()


# an L1 image's 8-bit form: the ratio L1 / L0 per channel, clipped to +-L1_RANGE, as
# 0.5 + ratio / (2 L1_RANGE), linear
L1_RANGE = 2.0


def _ratio8(v, l0):
    """An L1 image's 8-bit form (H, W, 3): L1 / L0 clipped to +-L1_RANGE."""
    ratio = np.clip(v / np.maximum(l0, 1e-12), -L1_RANGE, L1_RANGE)
    return np.round(255 * (0.5 + ratio / (2 * L1_RANGE))).astype(np.uint8)


def gltf_l1_pngs(l0, l1_images_xyz):
    """The L1 PNGs in the .glb's frame: Blender's exporter turns Z-up into glTF's Y-up, so
    glTF's (x, y, z) is Blender's (x, z, -y)."""
    x, y, z = (_pixels(image) for image in l1_images_xyz)
    return tuple(images.png_bytes(_ratio8(v, l0)) for v in (x, z, -y)) + (L1_RANGE,)


def _write_l1(tmp, base, l0, l1_images_xyz, exr):
    """The three L1 images of a directional lightmap (EXR, and an 8-bit PNG of L1 / L0),
    into tmp; returns their lightmaps.json entry."""
    files = {}
    for axis, image in zip(L1_AXES, l1_images_xyz):
        v = _pixels(image)
        name = f"{base}_L1{axis}"
        images.write_exr(os.path.join(tmp, f"{name}.exr"), v, half=exr == "HALF")
        images.write_png(os.path.join(tmp, f"{name}.png"), _ratio8(v, l0))
        files[axis] = dict(exr=f"{name}.exr", png=f"{name}.png")
    return dict(encoding="L1", space="world", files=files,
                evaluate="per channel, for a shading normal n' (unit, world space) and the surface's normal n: "
                         "L(n') = L0 * dot(n, n') + dot(L1, n'), L0 this lightmap, L1 = (x, y, z) from the three "
                         "images; at n' = n it is the lightmap itself",
                png_decode=f"L1 = L0 * (byte / 255 - 0.5) * {2 * L1_RANGE} (the ratio to L0 clipped to "
                           f"+-{L1_RANGE})")


def _dominant8(encoded):
    return np.round(255 * np.clip(encoded, 0, 1)).astype(np.uint8)


def gltf_dominant_png(image):
    """The dominant-direction PNG in the .glb's frame: direction (x, z, -y) of Blender's."""
    e = _pixels(image, 4).copy()
    e[..., 1], e[..., 2] = e[..., 2].copy(), 1.0 - e[..., 1]  # u + 1/2 per axis: -u + 1/2 = 1 - (u + 1/2)
    return images.png_bytes(_dominant8(e))


def _write_dominant(tmp, base, image, exr):
    """A dominant-direction image (EXR, and an 8-bit RGBA PNG) into tmp; returns its
    lightmaps.json entry."""
    e = _pixels(image, 4)
    name = f"{base}_dir"
    images.write_exr(os.path.join(tmp, f"{name}.exr"), e, half=exr == "HALF")
    images.write_png(os.path.join(tmp, f"{name}.png"), _dominant8(e))
    return dict(encoding="dominant", space="world", files=dict(dominant=dict(exr=f"{name}.exr", png=f"{name}.png")),
                evaluate="for a shading normal n' (unit, world space), with d = (r, g, b) - 0.5 and w = a of "
                         "this image (PNG: linear bytes / 255): L(n') = L0 * (dot(n', d) + 0.5) / max(w, 1e-4), "
                         "L0 this lightmap (Unity's directional lightmap decoding); at the surface's own "
                         "normal it is the lightmap itself")


def check_directory(directory):
    directory = os.path.abspath(bpy.path.abspath(directory))
    if not os.path.isdir(directory):
        try:
            os.makedirs(directory)
        except OSError as exc:
            raise OSError(f"cannot make the export folder {directory}: {exc.strerror}") from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise OSError(f"cannot write to {directory}: choose a folder you can write to")
    return directory


def export_lightmaps(context, directory, png="RGBM", exposure=1.0, exr="HALF"):
    """Write the set into directory; returns a report dict (files, objects, lightmaps). exr:
    HALF (half floats, ZIP: what engines load) or FLOAT (float32, ZIP)."""
    maps = baked_lightmaps()
    if not maps and scene_probes.STORE not in context.scene:
        raise ValueError("there is nothing baked to export: bake with Target = Lightmap, or with Light Probes on, "
                         "first")
    import addon_utils
    if not addon_utils.check("io_scene_gltf2")[1]:
        raise ValueError("the glTF 2.0 exporter is off: enable the 'glTF 2.0 format' add-on (Edit > Preferences > "
                         "Add-ons) and export again")
    directory = check_directory(directory)
    tmp = tempfile.mkdtemp(prefix=".radiosity-export-", dir=directory)
    try:
        entries, objects, pngs, l1_pngs, dominant_pngs = [], {}, {}, {}, {}
        for image, info in maps:
            rgb = _pixels(image)
            base = bpy.path.clean_name(image.name)
            files = dict(exr=f"{base}.exr", hdr=f"{base}.hdr", png=f"{base}.png")
            images.write_exr(os.path.join(tmp, files["exr"]), rgb, half=exr == "HALF")
            images.write_hdr(os.path.join(tmp, files["hdr"]), rgb)
            if png == "RGBM":
                px8, rng = images.rgbm(rgb)
                encoding = dict(png="RGBM", rgbm_range=rng, decode="rgb * a * range, then ^2.2 to linear")
            else:
                px8 = images.srgb8(rgb, exposure)
                encoding = dict(png="sRGB", exposure=exposure, decode="sRGB to linear, then / exposure")
            images.write_png(os.path.join(tmp, files["png"]), px8)
            # the glTF's copy: light over one scale (the MOZ_lightmap intensity), sRGB-encoded
            # so the 8 bits keep the dark end; the scale leaves out the brightest 0.1 % (a
            # lamp's rim would otherwise take the range from everything else)
            peak = rgb.max(-1)
            scale = float(max(np.percentile(peak[peak > 0], 99.9) if np.any(peak > 0) else 0.0, 1e-6))
            pngs[image.name] = (images.png_bytes(images.srgb8(rgb, 1.0 / scale)), scale)
            entry = dict(image=image.name, files=files, width=image.size[0], height=image.size[1],
                         content=info.get("content", "LIGHT"), units=info.get("units"),
                         texels_per_metre=info.get("texels_per_metre"), padding=info.get("padding"),
                         encoding=encoding,
                         exr=dict(pixel_type="half" if exr == "HALF" else "float", compression="zip"))
            l1 = l1_images(image.name)
            if len(l1) == len(L1_AXES):
                entry["directional"] = _write_l1(tmp, base, rgb, l1, exr)
                l1_pngs[image.name] = gltf_l1_pngs(rgb, l1)
            dominant = dominant_image(image.name)
            if dominant is not None:
                entry["directional"] = _write_dominant(tmp, base, dominant, exr)
                dominant_pngs[image.name] = gltf_dominant_png(dominant)
            entries.append(entry)
            for name in info.get("objects", []):
                ob = bpy.data.objects.get(name)
                if ob is None or ob.type != "MESH" or ob.data.uv_layers.get(LIGHTMAP_UV) is None:
                    continue
                lo, hi = _uv_rect(ob.data)
                names = [l.name for l in ob.data.uv_layers]
                scale = info.get("texel_scale", {}).get(name, 1.0)
                tpm = info.get("texels_per_metre")
                objects[name] = dict(image=image.name, uv_map=LIGHTMAP_UV, uv_channel=gltf.uv_channel(ob),
                                     texel_scale=scale, texels_per_metre=None if tpm is None else tpm * scale,
                                     blender_uv_index=names.index(LIGHTMAP_UV),
                                     # the Lightmap UVs are already atlas coordinates
                                     scale=[1.0, 1.0], offset=[0.0, 0.0], atlas_rect=[lo, hi])
        probe_files = scene_probes.export(context.scene, tmp)
        manifest = dict(generator="Radiosity Baker", version=1, lightmaps=entries, objects=objects,
                        probes="probes.json" if probe_files else None,
                        gltf=dict(file="scene.glb", extension="MOZ_lightmap", uv_set=1,
                                  texture="8-bit PNG, sRGB-encoded: linear = decoded x intensity / pi is E/pi"),
                        units="linear, W m^-2 sr^-1 (LIGHT: incident E/pi, COMBINED: outgoing)")
        with open(os.path.join(tmp, "lightmaps.json"), "w") as f:
            json.dump(manifest, f, indent=1)
        gltf.write_glb(context, os.path.join(tmp, "scene.glb"), maps, pngs, l1_pngs, dominant_pngs)
        written = sorted(os.listdir(tmp))
        for name in written:
            os.replace(os.path.join(tmp, name), os.path.join(directory, name))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dict(directory=directory, files=written, objects=sorted(objects), lightmaps=[e["image"] for e in entries])
