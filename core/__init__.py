"""Radiosity core: NumPy arrays in, NumPy arrays out. Never imports bpy."""
from .lights import AreaLight, PointLight, SpotLight, SunLight
from .scene import BakeWarning, Scene
from .textures import Texture
from .settings import QUALITY_PRESETS, BakeSettings
from .progress import Cancelled
from .bake import BakeResult, MemoryEstimateError, bake, estimate_bytes
from .atlas import unwrap, unwrap_isolated
from .lightmap import bake_lightmap
from .camera import Camera
from .surfaces import BakedLight, Surfaces
from .preview import PreviewSettings, render as render_preview

__all__ = [
    "AreaLight", "PointLight", "SpotLight", "SunLight", "Scene", "Texture", "BakeWarning", "QUALITY_PRESETS",
    "BakeSettings", "Cancelled", "BakeResult", "MemoryEstimateError", "bake", "estimate_bytes",
    "unwrap", "unwrap_isolated", "bake_lightmap", "Camera", "Surfaces", "BakedLight", "PreviewSettings",
    "render_preview",
]
