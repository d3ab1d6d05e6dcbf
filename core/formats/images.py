"""Image files from arrays, with nothing but numpy and zlib: PNG (8-bit), Radiance HDR (RGBE)
and OpenEXR (half or float32 scanlines, ZIP compressed or not). Arrays are (H, W, C) with row 0 at the
bottom, as Blender stores pixels; files are written top row first, as the formats expect.
Each file is written to a temporary name and moved into place, so it is whole or absent."""
import os
import struct
import zlib

import numpy as np


def _atomic(path, data):
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def png_bytes(pixels8):
    """pixels8 (H, W, 3 or 4) uint8, row 0 at the bottom."""
    img = np.ascontiguousarray(np.asarray(pixels8, np.uint8)[::-1])
    h, w, c = img.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * c)], 1).tobytes()

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    colour = {3: 2, 4: 6}[c]
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def write_png(path, pixels8):
    _atomic(path, png_bytes(pixels8))


def read_png(path):
    """(H, W, C) uint8, row 0 at the bottom; 8-bit RGB or RGBA, non-interlaced only."""
    with open(path, "rb") as f:
        return png_decode(f.read(), path)


def png_decode(data, path="PNG data"):
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path} is not a PNG file")
    pos, idat, w = 8, [], None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or colour not in (2, 6) or interlace:
                raise ValueError(f"{path}: only 8-bit RGB/RGBA non-interlaced PNGs are read")
            c = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat.append(body)
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8).reshape(h, 1 + w * c)
    out = np.zeros((h, w * c), np.int32)
    prev = np.zeros(w * c, np.int32)
    for y in range(h):
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 255
        elif f in (1, 3, 4):
            cur = np.zeros(w * c, np.int32)
            for x in range(w * c):  # sequential by nature; screenshots are small
                a = cur[x - c] if x >= c else 0
                b = prev[x]
                if f == 1:
                    cur[x] = (line[x] + a) & 255
                elif f == 3:
                    cur[x] = (line[x] + (a + b) // 2) & 255
                else:
                    cc = prev[x - c] if x >= c else 0
                    p = a + b - cc
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - cc)
                    pr = a if pa <= pb and pa <= pc else (b if pb <= pc else cc)
                    cur[x] = (line[x] + pr) & 255
        else:
            raise ValueError(f"{path}: bad PNG filter {f}")
        out[y] = cur
        prev = cur
    return out.reshape(h, w, c)[::-1].astype(np.uint8)


def hdr_bytes(rgb):
    """Radiance RGBE, flat (uncompressed) scanlines."""
    img = np.maximum(np.asarray(rgb, np.float64)[::-1, :, :3], 0)
    h, w, _ = img.shape
    top = img.max(2)
    mant, expo = np.frexp(top)
    scale = np.where(top > 1e-32, mant * 256.0 / np.maximum(top, 1e-300), 0)
    rgbe = np.zeros((h, w, 4), np.uint8)
    rgbe[..., :3] = np.clip(img * scale[..., None], 0, 255).astype(np.uint8)
    rgbe[..., 3] = np.where(top > 1e-32, expo + 128, 0).astype(np.uint8)
    head = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode()
    return head + rgbe.tobytes()


def write_hdr(path, rgb):
    _atomic(path, hdr_bytes(rgb))


EXR_HALF_MAX = 65504.0  # the largest finite half float
ZIP_LINES = 16  # scanlines per block in OpenEXR's ZIP compression


def exr_bytes(rgb, half=True, zip_compression=True):
    """OpenEXR of R, G, B (and A, given four channels), scanlines top to bottom: half floats
    (values above 65504 clipped to it) or float32; ZIP compressed (zlib over blocks of 16
    lines, bytes split in two halves and delta coded first, as the format defines; a block
    that would grow is stored as it is) or not."""
    img = np.asarray(rgb, np.float32)
    img = img[::-1, :, :4] if img.shape[2] == 4 else img[::-1, :, :3]
    if half:
        img = np.minimum(img, EXR_HALF_MAX).astype(np.float16)
    img = np.ascontiguousarray(img)
    h, w, c = img.shape
    names = "RGBA"[:c]
    order = sorted(range(c), key=lambda k: names[k])  # channels in alphabetical order

    def attr(name, kind, value):
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value

    pixel_type = 1 if half else 2
    chans = b"".join(c.encode() + b"\0" + struct.pack("<iBBBBii", pixel_type, 0, 0, 0, 0, 1, 1)
                     for c in sorted(names)) + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = (struct.pack("<ii", 20000630, 2) + attr("channels", "chlist", chans)
              + attr("compression", "compression", bytes([3 if zip_compression else 0]))
              + attr("dataWindow", "box2i", box)
              + attr("displayWindow", "box2i", box) + attr("lineOrder", "lineOrder", b"\0")
              + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<ff", 0, 0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0")
    # per line the channels in alphabetical order (A,) B, G, R, each a row of values
    planes = img[..., order].transpose(0, 2, 1).reshape(h, -1)
    step = ZIP_LINES if zip_compression else 1
    blocks = []
    for y in range(0, h, step):
        raw = planes[y:y + step].tobytes()
        blocks.append((y, _zip_block(raw) if zip_compression else raw))
    start = len(header) + 8 * len(blocks)
    offsets, pos = [], start
    for _, data in blocks:
        offsets.append(pos)
        pos += 8 + len(data)
    table = struct.pack(f"<{len(blocks)}Q", *offsets)
    return header + table + b"".join(struct.pack("<ii", y, len(data)) + data for y, data in blocks)


def _zip_block(raw):
    """One block of OpenEXR's ZIP compression: the bytes reordered (the even-numbered ones,
    then the odd-numbered ones), each then stored as its difference to the one before plus
    128 (mod 256), then zlib; the raw bytes when that is no smaller."""
    b = np.frombuffer(raw, np.uint8)
    order = np.concatenate([b[0::2], b[1::2]])
    delta = order.copy()
    delta[1:] = (order[1:].astype(np.int16) - order[:-1] + 128).astype(np.uint8)
    packed = zlib.compress(delta.tobytes(), 6)
    return packed if len(packed) < len(raw) else raw


def write_exr(path, rgb, half=True, zip_compression=True):
    _atomic(path, exr_bytes(rgb, half, zip_compression))


def rgbm(rgb, max_range=None):
    """8-bit RGBM: value = rgb8 / 255 * a / 255 * range, with rgb in the gamma-2.2 space of
    the usual RGBM decoders; returns (pixels8, range)."""
    img = np.maximum(np.asarray(rgb, np.float64)[..., :3], 0)
    g = img ** (1 / 2.2)
    rng = float(max_range or max(float(g.max()), 1e-6))
    m = np.clip(g.max(2) / rng, 1 / 255, 1.0)
    m = np.ceil(m * 255) / 255
    out = np.zeros(img.shape[:2] + (4,), np.uint8)
    out[..., :3] = np.clip(np.round(g / (m[..., None] * rng) * 255), 0, 255).astype(np.uint8)
    out[..., 3] = np.round(m * 255).astype(np.uint8)
    return out, rng


def from_rgbm(pixels8, rng):
    p = pixels8.astype(np.float64) / 255
    return (p[..., :3] * p[..., 3:4] * rng) ** 2.2


def srgb8(rgb, exposure=1.0):
    """Linear light -> 8-bit sRGB, clipped at 1 (a plain tone map: exposure, then clamp)."""
    c = np.clip(np.asarray(rgb, np.float64)[..., :3] * exposure, 0, 1)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.round(s * 255).astype(np.uint8)
