"""Radiosity core: NumPy arrays in, NumPy arrays out. Never imports bpy."""
from .common.errors import Cancelled, MemoryEstimateError
from .lightmap.atlas import unwrap
from .lightmap.gather import bake_lightmap
from .lightmap.relight import relight_lightmap
from .preview.camera import Camera
from .preview.surfaces import BakedLight, Surfaces
from .preview.tracer import PreviewSettings
from .preview.tracer import render as render_preview
from .probes.gather import Probes, bake_probes
from .radiosity.bake import BakeResult, bake, estimate_bytes
from .radiosity.estimate import estimate
from .radiosity.relight import SceneChanged
from .radiosity.settings import QUALITY_PRESETS, BakeSettings
from .radiosity.stored import load as load_transport
from .radiosity.stored import load_lightmaps
from .radiosity.stored import save as save_transport
from .scene.lights import AreaLight, PointLight, SpotLight, SunLight
from .scene.scene import BakeWarning, Scene
from .scene.textures import Texture

__all__ = [
    "AreaLight", "PointLight", "SpotLight", "SunLight", "Scene", "Texture", "BakeWarning", "QUALITY_PRESETS",
    "BakeSettings", "Cancelled", "BakeResult", "MemoryEstimateError", "bake", "estimate", "estimate_bytes",
    "unwrap", "bake_lightmap", "relight_lightmap", "SceneChanged", "save_transport",
    "load_transport", "load_lightmaps", "Camera", "Surfaces", "BakedLight", "PreviewSettings",
    "render_preview", "Probes", "bake_probes",
]
