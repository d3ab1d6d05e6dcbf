"""Bake settings: the quality presets and the explicit knobs that override them."""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from ..common.parallel import machine_threads

QUALITY_PRESETS = {
    # target patch count, gather rays per patch side, light samples per patch side, tolerance;
    # per lightmap texel: final-gather rays and light samples; and the solve a lightmap gathers
    # from (lightmap_*: its texels resample each patch's light, so many small patches with few
    # rays each beat fewer, cleaner ones at the same cost: the Cornell lightmap at 256^2 with 32
    # light samples is off Cycles' by 3.2 % at 16000 patches x 128 rays, 3.4 % at 4000 x 768,
    # 4.2 % at 2000 x 256)
    # the near field (nearfield.py) is followed one close hit deep at draft, six at the others
    "draft": dict(target_patches=1500, rays_per_patch=128, light_samples=32, tolerance=1e-3, near_hits=1,
                  texel_rays=32, texel_light_samples=16),
    # a crease corner's own gather is the colour attributes' noise: at medium twice the patches'
    # rays take the Cornell box's corners from 2.10 to 1.93 % RMS, the window room's from 2.06
    # to 1.85 %; at high 4096 take the Cornell box from 1.84 to 0.98 % (+1.3 s). At high what
    # is left is the patches' own noise: the window room's corners at seeds 0 / 1 are 1.54 /
    # 1.47 % off with 1024 rays a patch, 1.20 / 1.10 with 1536, 0.88 / 0.83 with 2048 (the mean
    # of four seeds' bakes at 1024: 0.73 %; 8192 corner rays or 1024 light samples: no change);
    # the Cornell box 0.98 / 1.07 -> 0.86 / 0.95, the lamp room 0.72 -> 0.67 (+25-60 % time).
    # Its lightmaps gather from 16000 patches x 1024 rays: their texels' own gather is their noise
    "medium": dict(target_patches=4000, rays_per_patch=768, light_samples=64, tolerance=1e-4, corner_rays=1536,
                   texel_rays=80, texel_light_samples=48, lightmap_patches=16000, lightmap_rays_per_patch=128),
    # at high, crease corners with a mirror or glass piece in front cast 8 x corner_rays (the
    # others' 8 / 3 x, lens_corner_rays): the mirror-and-glass Cornell box's corners come out
    # 0.95 / 0.93 / 0.94 / 1.02 % RMS over seeds 0-3 in 56 s a bake, against 1.19 / 1.07 % at
    # seeds 0 / 1 in 48 s with 8 / 3 x; 12 x gave 1.03 / 1.06 % at seeds 0 / 3: what is left
    # is not their noise
    "high": dict(target_patches=16000, rays_per_patch=2048, light_samples=512, tolerance=1e-5, corner_rays=4096,
                 texel_rays=256, texel_light_samples=128, lightmap_rays_per_patch=1024, lens_corner_rays=8.0),
}


@dataclass(frozen=True)
class BakeSettings:
    """Every knob of a bake (core.bake's keywords); from_quality() starts from a preset."""
    target_patches: int = 4000
    patch_size: float | None = None  # world units; overrides target_patches when given
    rays_per_patch: int = 768
    light_samples: int = 64
    corner_light_samples: int | None = None  # per corner; default 2 x light_samples
    corner_rays: int | None = None  # gather rays per crease or border corner; default rays_per_patch
    # ... times this at those with a mirror or glass piece in front (corners.py says why)
    lens_corner_rays: float = 8 / 3
    near_hits: int = 6  # close hits a crease corner's or texel's ray follows (nearfield.py)
    tolerance: float = 1e-4
    texel_rays: int = 64
    texel_light_samples: int = 32
    max_iterations: int = 1000
    threads: int = field(default_factory=machine_threads)  # worker threads
    hard_edge_degrees: float = 30.0  # corners average indirect light only across smoother edges
    memory_limit: int | None = None  # bytes; default: what the machine has available
    lightmap_patches: int | None = None  # target_patches of a solve made for lightmaps (default: the preset's)
    lightmap_rays_per_patch: int | None = None  # and its rays_per_patch (default: the preset's)
    refine_gaps: bool = True  # split patches finer where surfaces face each other closer than a patch

    @classmethod
    def from_quality(cls, quality: str = "medium", **overrides: Any) -> BakeSettings:
        """The preset `quality` (a QUALITY_PRESETS key) with the given settings replacing its
        values (None leaves a value as the preset has it); checked."""
        if quality not in QUALITY_PRESETS:
            raise ValueError(f"unknown quality {quality!r}: use one of {', '.join(QUALITY_PRESETS)}")
        known = {f.name for f in fields(cls)}
        bad = set(overrides) - known
        if bad:
            raise TypeError(f"unknown bake setting(s): {', '.join(sorted(bad))}")
        given = {k: v for k, v in overrides.items() if v is not None}
        preset = QUALITY_PRESETS[quality]
        if "rays_per_patch" in given and "corner_rays" not in given and "corner_rays" in preset:
            # crease corners keep the preset's multiple of the patches' rays
            given["corner_rays"] = int(given["rays_per_patch"]) * preset["corner_rays"] // preset["rays_per_patch"]
        s = replace(cls(), **{**preset, **given})
        s.check()
        return s

    def check(self) -> None:
        """Raise ValueError for a setting out of its range."""
        if self.patch_size is not None and not (self.patch_size > 0):
            raise ValueError("patch_size must be a positive length in scene units")
        for name in ("target_patches", "rays_per_patch", "light_samples", "max_iterations", "threads",
                     "texel_rays", "texel_light_samples", "near_hits"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1")
        for name in ("corner_light_samples", "corner_rays"):
            value = getattr(self, name)
            if value is not None and int(value) < 1:
                raise ValueError(f"{name} must be at least 1 (or None for its default)")
        if not self.lens_corner_rays >= 1:
            raise ValueError("lens_corner_rays must be at least 1 (a multiple of the corners' rays)")
        if not (0 < self.tolerance < 1):
            raise ValueError("tolerance must lie between 0 and 1 (a relative residual)")

    @property
    def corner_samples(self) -> int:
        return self.corner_light_samples or 2 * self.light_samples

    @property
    def crease_rays(self) -> int:
        return self.corner_rays or self.rays_per_patch


def lightmap_solve(kw: dict) -> dict:
    """core.bake keywords kw for a solve that lightmaps will gather from: the preset's
    lightmap_* patch count and rays, unless kw sets the patches or rays itself; its crease
    corners take as many rays as its patches (the lightmap, not the corners, is what it is for)."""
    cfg = BakeSettings.from_quality(kw.get("quality", "medium"))
    out = dict(kw)
    own = cfg.lightmap_patches or cfg.lightmap_rays_per_patch
    if own and not any(k in kw for k in ("patch_size", "target_patches", "rays_per_patch")):
        out["target_patches"] = cfg.lightmap_patches or cfg.target_patches
        out["rays_per_patch"] = cfg.lightmap_rays_per_patch or cfg.rays_per_patch
    out.setdefault("corner_rays", out.get("rays_per_patch", cfg.rays_per_patch))
    return out
