"""Read, write and post-process binary glTF (.glb) files with the standard library only.
Format code, no bpy: the exporter writes the scene, this adds what it cannot say.

The main entry point is :func:`add_moz_lightmap`, which embeds one PNG lightmap per
material into an exported .glb and references it from the material through the
``MOZ_lightmap`` extension::

    "materials": [{ ..., "extensions": {"MOZ_lightmap":
        {"index": <texture index>, "texCoord": 1, "intensity": <float>}}}]

GLB layout (glTF 2.0 spec, "Binary glTF Layout"): a 12-byte header
(magic ``glTF``, version 2, total length), then chunks of (uint32 length, uint32 type,
payload). The first chunk is JSON (type ``JSON``, padded with spaces to a multiple of
4 bytes), the optional second one is the binary buffer 0 (type ``BIN\\0``, padded with
zeros to a multiple of 4 bytes). ``buffers[0]`` has no ``uri`` and its ``byteLength``
is the unpadded-or-padded BIN length (the spec allows up to 3 bytes of padding).
"""
import json
import struct

GLB_MAGIC = 0x46546C67  # b"glTF"
CHUNK_JSON = 0x4E4F534A  # b"JSON"
CHUNK_BIN = 0x004E4942  # b"BIN\0"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# glTF sampler enums (WebGL constants)
LINEAR = 9729
LINEAR_MIPMAP_LINEAR = 9987
CLAMP_TO_EDGE = 33071

EXTENSION = "MOZ_lightmap"


def _pad4(n):
    return (-n) % 4


def read_glb(path_or_bytes):
    """Return (gltf_json: dict, bin_chunk: bytes) of a .glb (bin is b"" when absent)."""
    if isinstance(path_or_bytes, (bytes, bytearray)):
        data = bytes(path_or_bytes)
    else:
        with open(path_or_bytes, "rb") as f:
            data = f.read()
    if len(data) < 20:
        raise ValueError("not a GLB: too short")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC:
        raise ValueError("not a GLB: bad magic")
    if version != 2:
        raise ValueError(f"unsupported GLB version {version}")
    if length != len(data):
        raise ValueError(f"GLB header says {length} bytes, file has {len(data)}")
    offset = 12
    gltf, bin_chunk = None, b""
    while offset < length:
        chunk_len, chunk_type = struct.unpack_from("<II", data, offset)
        payload = data[offset + 8: offset + 8 + chunk_len]
        if len(payload) != chunk_len:
            raise ValueError("GLB chunk runs past the end of the file")
        if gltf is None:
            if chunk_type != CHUNK_JSON:
                raise ValueError("first GLB chunk is not JSON")
            gltf = json.loads(payload.decode("utf-8"))
        elif chunk_type == CHUNK_BIN and not bin_chunk:
            bin_chunk = payload
        # other chunk types must be ignored (spec)
        offset += 8 + chunk_len
    if gltf is None:
        raise ValueError("GLB has no JSON chunk")
    return gltf, bin_chunk


def glb_bytes(gltf, bin_chunk=b""):
    """Serialise (json, bin) into GLB bytes with both chunks 4-byte aligned."""
    js = json.dumps(gltf, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    js += b" " * _pad4(len(js))
    parts = [struct.pack("<II", len(js), CHUNK_JSON), js]
    if bin_chunk:
        b = bytes(bin_chunk) + b"\0" * _pad4(len(bin_chunk))
        parts += [struct.pack("<II", len(b), CHUNK_BIN), b]
    body = b"".join(parts)
    return struct.pack("<III", GLB_MAGIC, 2, 12 + len(body)) + body


def write_glb(path, gltf, bin_chunk=b""):
    with open(path, "wb") as f:
        f.write(glb_bytes(gltf, bin_chunk))


def _png_bytes(src):
    if isinstance(src, (bytes, bytearray)):
        data = bytes(src)
    else:
        with open(src, "rb") as f:
            data = f.read()
    if not data.startswith(PNG_SIGNATURE):
        raise ValueError(f"lightmap for {src!r:.60} is not a PNG")
    return data


L1_EXTENSION = "RADIOSITY_lightmap_l1"


def add_l1_lightmap(glb_in, glb_out, material_to_l1, tex_coord=1):
    """Embed a directional lightmap's L1 PNGs into a .glb and name them in each material's
    ``RADIOSITY_lightmap_l1`` extension (docs/DIRECTIONAL.md): {"x", "y", "z": {"index":
    texture, "texCoord": n}, "range": r}, each texture the ratio L1 / L0 of one axis of the
    glTF's own frame as 0.5 + ratio / (2 r), linear. material_to_l1: {material name: (x, y, z
    PNG bytes, range)}; tex_coord: an int or a dict by material name. Returns {glTF material
    index: (x, y, z texture indices)}."""
    def ext(index, tc, rng):
        out = {axis: {"index": i, "texCoord": tc} for axis, i in zip("xyz", index)}
        out["range"] = float(rng)
        return out
    pngs = {name: (dict(zip("xyz", v[:3])), v[3]) for name, v in material_to_l1.items()}
    return _add_textures(glb_in, glb_out, L1_EXTENSION, "lightmap_l1", pngs, tex_coord, ext)


DOMINANT_EXTENSION = "RADIOSITY_lightmap_dominant"


def add_dominant_lightmap(glb_in, glb_out, material_to_png, tex_coord=1):
    """Embed a dominant-direction lightmap's PNG into a .glb and name it in each material's
    ``RADIOSITY_lightmap_dominant`` extension (docs/DIRECTIONAL.md): {"index": texture,
    "texCoord": n}, RGB the direction in the glTF's own frame plus 1/2, A the rebalancing
    factor, linear. material_to_png: {material name: PNG bytes}; tex_coord: an int or a dict
    by material name. Returns {glTF material index: (texture index,)}."""
    pngs = {name: ({"": png}, None) for name, png in material_to_png.items()}
    return _add_textures(glb_in, glb_out, DOMINANT_EXTENSION, "lightmap_dir", pngs, tex_coord,
                         lambda index, tc, _: {"index": index[0], "texCoord": tc})


def _add_textures(glb_in, glb_out, extension, label, material_pngs, tex_coord, describe):
    """Embed PNGs into a .glb and add `extension` to the materials they belong to.
    material_pngs: {material name: ({suffix: PNG bytes}, extra)}; describe(texture indices,
    texCoord, extra) gives the extension's value."""
    gltf, bin_chunk = read_glb(glb_in)
    materials = gltf.get("materials", [])
    blob = _open_blob(gltf, bin_chunk)
    sampler = _add_sampler(gltf, LINEAR)
    result = {}
    for name, (pngs, extra) in material_pngs.items():
        hits = [i for i, m in enumerate(materials) if m.get("name") == name]
        if not hits:
            raise KeyError(f"no glTF material named {name!r}")
        tc = int(tex_coord[name] if isinstance(tex_coord, dict) else tex_coord)
        index = tuple(_embed_png(gltf, blob, png, f"{label}{suffix}_{name}", sampler) for suffix, png in pngs.items())
        for i in hits:
            materials[i].setdefault("extensions", {})[extension] = describe(index, tc, extra)
            result[i] = index
    _close_blob(gltf, blob, glb_out, extension if result else None)
    return result


def _open_blob(gltf, bin_chunk):
    """The binary chunk as a bytearray to append to (buffer 0, which must be the .glb's own)."""
    buffers = gltf.setdefault("buffers", [])
    if not buffers:
        buffers.append({"byteLength": 0})
    if "uri" in buffers[0]:
        raise ValueError("buffer 0 has a uri: not a self-contained .glb")
    return bytearray(bin_chunk[: buffers[0].get("byteLength", len(bin_chunk))])


def _add_sampler(gltf, min_filter):
    samplers = gltf.setdefault("samplers", [])
    samplers.append({"magFilter": LINEAR, "minFilter": min_filter, "wrapS": CLAMP_TO_EDGE, "wrapT": CLAMP_TO_EDGE})
    return len(samplers) - 1


def _embed_png(gltf, blob, png, name, sampler):
    """png appended to blob as a bufferView, image and texture; returns the texture index."""
    views, images = gltf.setdefault("bufferViews", []), gltf.setdefault("images", [])
    textures = gltf.setdefault("textures", [])
    blob += b"\0" * _pad4(len(blob))  # bufferView offsets 4-byte aligned
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(png)})
    blob += png
    images.append({"mimeType": "image/png", "bufferView": len(views) - 1, "name": name})
    textures.append({"sampler": sampler, "source": len(images) - 1})
    return len(textures) - 1


def _close_blob(gltf, blob, glb_out, extension=None):
    """Drop the lists left empty, list extension as used, and write the .glb with blob."""
    for name in ("images", "textures", "samplers", "bufferViews"):
        if name in gltf and not gltf[name]:
            del gltf[name]
    if extension is not None:
        used = gltf.setdefault("extensionsUsed", [])
        if extension not in used:
            used.append(extension)
    blob += b"\0" * _pad4(len(blob))
    gltf["buffers"][0]["byteLength"] = len(blob)
    if not blob:
        del gltf["buffers"]
    write_glb(glb_out, gltf, bytes(blob))


def add_moz_lightmap(glb_in, glb_out, material_to_png, intensity, tex_coord=1,
                     mipmaps=False, require_texcoord=True):
    """Embed lightmap PNGs into a .glb and attach them with ``MOZ_lightmap``.

    glb_in, glb_out: paths (may be the same path).
    material_to_png: {material name or index: PNG path or PNG bytes}. A name applies to
        every glTF material of that name (Blender's exporter can emit several variants of
        one Blender material). Identical PNGs are stored once.
    intensity: the factor the viewer multiplies the texture by (the scale the linear
        values were divided by before 8-bit quantisation). A float, or a dict with the
        same keys as material_to_png.
    tex_coord: the TEXCOORD_n set the lightmap uses (1 = second UV map): an int, or a dict
        with the same keys as material_to_png.
    mipmaps: sampler minFilter LINEAR_MIPMAP_LINEAR instead of LINEAR.
    require_texcoord: raise if a primitive using a lightmapped material lacks
        TEXCOORD_<tex_coord>.
    Returns {glTF material index: texture index}.
    """
    gltf, bin_chunk = read_glb(glb_in)
    materials = gltf.get("materials", [])

    # resolve keys -> material indices
    targets = {}  # material index -> (png bytes, intensity)
    for key, src in material_to_png.items():
        scale = intensity[key] if isinstance(intensity, dict) else intensity
        tc = int(tex_coord[key] if isinstance(tex_coord, dict) else tex_coord)
        if isinstance(key, int):
            if not 0 <= key < len(materials):
                raise KeyError(f"material index {key} out of range ({len(materials)} materials)")
            hits = [key]
        else:
            hits = [i for i, m in enumerate(materials) if m.get("name") == key]
            if not hits:
                names = [m.get("name") for m in materials]
                raise KeyError(f"no glTF material named {key!r}; the file has {names}")
        png = _png_bytes(src)
        for i in hits:
            targets[i] = (png, float(scale), tc)

    if require_texcoord:
        for mesh in gltf.get("meshes", []):
            for prim in mesh.get("primitives", []):
                attr = f"TEXCOORD_{targets[prim['material']][2]}" if prim.get("material") in targets else None
                if attr is not None and attr not in prim.get("attributes", {}):
                    raise ValueError(
                        f"mesh {mesh.get('name')!r} uses material "
                        f"{materials[prim['material']].get('name')!r} but has no {attr}")

    blob = _open_blob(gltf, bin_chunk)
    sampler_index = _add_sampler(gltf, LINEAR_MIPMAP_LINEAR if mipmaps else LINEAR)
    texture_of_png = {}
    result = {}
    for mat_index in sorted(targets):
        png, scale, tc = targets[mat_index]
        tex_index = texture_of_png.get(png)
        if tex_index is None:
            tex_index = texture_of_png[png] = _embed_png(
                gltf, blob, png, f"lightmap_{materials[mat_index].get('name', mat_index)}", sampler_index)
        ext = materials[mat_index].setdefault("extensions", {})
        ext[EXTENSION] = {"index": tex_index, "texCoord": tc, "intensity": scale}
        result[mat_index] = tex_index
    if not targets:  # nothing added: drop the unused sampler
        gltf["samplers"].pop()
    _close_blob(gltf, blob, glb_out, EXTENSION if targets else None)
    return result
