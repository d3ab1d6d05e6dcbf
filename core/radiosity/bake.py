"""core.bake: the lecture's pipeline end to end, patches -> form factors -> solve -> reconstruct."""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..common.contact import Contact
from ..common.errors import MemoryEstimateError
from ..common.memory import PeakMemory, available_memory, release_free
from ..common.parallel import cluster_active
from ..common.progress import Beside, Tracker
from ..common.rays import RayCaster
from ..common.topology import interior_backs
from ..scene.scene import Scene
from ..scene.textures import corner_albedo as corner_albedo_of
from ..scene.textures import patch_and_corner_albedo
from . import reconstruct, transport
from . import relight as relight_checks
from .direct import CHUNK_RAYS
from .patches import Patches, cell_areas, patch_size_for, split_counts
from .pressed import free_fraction
from .refine import gap_splits
from .settings import BakeSettings
from .solve import count_type, solve
from .transport import Transport

# progress(fraction, stage): the whole run's fraction done (0 to 1) and the stage's name
Progress = Callable[[float, str], object]
# cancel(): true once the caller wants the run stopped (it then raises core.Cancelled)
Cancel = Callable[[], bool]


def estimate_bytes(n_patches: int, n_triangles: int, n_lights: int, settings: BakeSettings,
                   distributed: bool = False, rays_per_side: float | None = None) -> int:
    """Upper estimate of the bake's peak memory, from counts alone; distributed: the
    caller's, on a cluster, whose workers keep the form factors (what comes back of the
    gather is its first-bounce and emitter records); rays_per_side: the sides' mean gather
    rays (default settings.rays_per_patch; a fine mesh's sides cast fewer, transport.side_rays)."""
    S = 2 * n_patches
    rays = settings.rays_per_patch if rays_per_side is None else rays_per_side
    # form factors: at most an entry a gather ray (a column and a count, solve.CSR) and its
    # share of the records kept beside them
    entry = 4 + np.dtype(count_type(settings.rays_per_patch)).itemsize + 1
    gather = S * rays * (2 if distributed else entry)
    per_side = S * (n_lights + 12) * 8 * 3          # side arrays, direct light, solve vectors
    chunk = CHUNK_RAYS * 400 * max(1, settings.threads)
    corners = 3 * n_triangles * (n_lights + 40) * 8
    bvh = n_triangles * 200
    return int(gather + per_side + chunk + corners + bvh + n_patches * 300)


@dataclass(frozen=True)
class GatherInputs:
    """What a final gather from a solution (core.lightmap) needs beyond BakeResult's public
    arrays: the geometry and rays the solution was made from, and the parts of its solve that
    a gather ray's hit must take apart. P patches, S = 2 P patch sides (side 2 p + b, b = 1
    the back), T triangles, L lights.

    scene                    the baked Scene
    patches                  its Patches (patch_size, tri, locate())
    transport                the Transport the solve ran on (uneven: sides whose hit points
                             take their own direct light)
    settings                 the BakeSettings of the bake (texel_rays, texel_light_samples, threads)
    patch_albedo             (P, 3) albedo per patch, textures applied (unless a relight replaced them)
    side_direct              (S, 3) direct light E/pi at each side, from light objects and sampled emitters
    side_unsampled_emission  (S, 3) each side's own emission, where its triangle is not among
                             the sampled emitters (gather rays are the only way to find it)
    """
    scene: Scene
    patches: Patches
    transport: Transport
    settings: BakeSettings
    patch_albedo: np.ndarray
    side_direct: np.ndarray
    side_unsampled_emission: np.ndarray


class BakeResult:
    """Radiance (W m^-2 sr^-1) and incident light E/pi of a baked scene, float32.

    triangle_radiance, triangle_radiance_back      (T, 3) outgoing, per triangle side
    triangle_irradiance, triangle_irradiance_back  (T, 3) E/pi, per triangle side
    corner_radiance, corner_irradiance             (T, 3, 3) front side, at each corner
    corner_indirect                                (T, 3, 3) the indirect part of corner_irradiance
    vertex_radiance, vertex_irradiance             (V, 3) front side, corners averaged
    patch_radiance, patch_irradiance               (P, 2, 3) front and back per patch (the
                                                   mean over its area, any part of it pressed
                                                   against another surface black)
    patch_corners, patch_triangle                  (P, 3, 3) positions, (P,) input triangle
    stats                                          dict
    """

    def __init__(self, scene, patches, tr, settings, albedo, emission, light_scale, stats, tracker=None,
                 patch_albedo=None, corner_albedo=None, solved=None, textured=None, fingerprint=None):
        self._scene, self._patches, self._transport, self._settings = scene, patches, tr, settings
        self.albedo, self.emission, self.light_scale = albedo, emission, light_scale
        # what a relight must find unchanged (relight.fingerprint), of the baked geometry
        self.fingerprint = fingerprint if fingerprint is not None else relight_checks.fingerprint(scene)
        # the gather records' own texture colours apply unless a relight replaced the albedo
        self._textured = (patch_albedo is not None) if textured is None else textured
        if patch_albedo is None:  # float32, as patch_and_corner_albedo makes it
            patch_albedo = albedo[patches.tri].astype(np.float32)
            corner_albedo = corner_albedo_of(albedo)
        self._patch_albedo, self._corner_albedo = patch_albedo, corner_albedo
        t0 = time.perf_counter()
        if solved is None:  # else solved by the caller (bake runs the solve beside the corners)
            solved = solve(tr, patches, scene, patch_albedo, emission, light_scale, settings.tolerance,
                           settings.max_iterations, tracker)
        R, H, D, Le_g, it, residual = solved
        del solved  # R and H go once the corners are made
        self._side_direct, self._side_unsampled_emission = D, Le_g  # for lightmaps' final gather (gather_inputs)
        # the solve's R and H are each side's mean over its free part (pressed.py); what is
        # reported per patch and per triangle is the mean over its whole area, the pressed
        # part black, as a Cycles bake of the face gives it
        cover = (1.0 / tr.scale)[:, None].astype(H.dtype)
        H_area = H * cover
        L = R * cover  # the reflected part first, for the energy balance; emission added next
        del cover
        area_side = np.repeat(patches.area, 2)
        # energy balance: light reflected off all surfaces, and what was absorbed (a channel
        # at a time, each summed in float64)
        reflected = np.pi * np.array([area_side @ L[:, k].astype(np.float64) for k in range(3)])
        absorbed = np.pi * np.array([area_side @ H_area[:, k].astype(np.float64) for k in range(3)]) - reflected
        del area_side
        L.reshape(-1, 2, 3)[...] += emission[patches.tri][:, None, :]
        T = len(scene.triangles)
        self.patch_triangle = patches.tri     # (P,) the input triangle it belongs to
        # what is reported is float32 (Blender's colour attributes and images are): at a
        # million triangles the results in float64 would be 0.6 GB
        self.triangle_radiance, self.triangle_radiance_back = _f32(reconstruct.per_triangle(patches, L, T))
        self.triangle_irradiance, self.triangle_irradiance_back = _f32(reconstruct.per_triangle(patches, H_area, T))
        self.patch_radiance = L.reshape(-1, 2, 3).astype(np.float32, copy=False)
        del L
        self.patch_irradiance = H_area.reshape(-1, 2, 3).astype(np.float32, copy=False)
        del H_area
        if tracker is not None:
            tracker.update("reconstruct", 0.0, force=True)
        # the indirect part stays apart for the preview, which samples the direct light per pixel
        self.corner_irradiance, self.corner_radiance, self.corner_indirect = reconstruct.corners(
            tr, scene, H, D, R, Le_g, emission, corner_albedo, patch_albedo, light_scale, self._textured)
        del R, H
        self.vertex_radiance = reconstruct.per_vertex(scene, self.corner_radiance).astype(np.float32)
        self.vertex_irradiance = reconstruct.per_vertex(scene, self.corner_irradiance).astype(np.float32)
        stats = dict(stats)
        stats.update(
            iterations=it,
            residual=residual,
            solve_seconds=time.perf_counter() - t0,
            reflected_power=reflected.tolist(),
            absorbed_power=absorbed.tolist(),
            # and what was emitted
            emitted_power=(2 * np.pi * (scene.area[:, None] * emission).sum(0)
                           + sum((l.scale * s for l, s in zip(scene.lights, light_scale)
                                  if not hasattr(l, "strength")), np.zeros(3))).tolist(),
        )
        self.stats = stats

    @property
    def patch_corners(self) -> np.ndarray:
        """(P, 3, 3) where each patch lies, made when asked (Patches.corners)."""
        return self._patches.corners

    def gather_inputs(self) -> GatherInputs:
        """What a final gather from this solution needs (GatherInputs); the arrays are this
        result's own, not copies."""
        return GatherInputs(self._scene, self._patches, self._transport, self._settings, self._patch_albedo,
                            self._side_direct, self._side_unsampled_emission)

    def relight(self, albedo: ArrayLike | None = None, emission: ArrayLike | None = None,
                light_scale: ArrayLike | None = None) -> BakeResult:
        """Re-solve with new colours or light intensities; reuses every ray of the bake.
        A new albedo is per triangle and replaces the scene's textures too."""
        t0 = time.perf_counter()
        scene = self._scene
        T = len(scene.triangles)
        pa, ca = (self._patch_albedo, self._corner_albedo) if albedo is None else (None, None)
        albedo = self.albedo if albedo is None else _checked_albedo(albedo, T, scene)
        emission = self.emission if emission is None else _checked_emission(emission, T)
        light_scale = self.light_scale if light_scale is None else _light_scale(light_scale, len(scene.lights))
        stats = dict(self.stats, rays=0, relit=True)
        r = BakeResult(scene, self._patches, self._transport, self._settings, albedo, emission, light_scale, stats,
                       patch_albedo=pa, corner_albedo=ca, fingerprint=self.fingerprint)
        r.stats["seconds"] = time.perf_counter() - t0
        return r

    def changes(self, scene: Scene) -> list[str]:
        """What of scene only a new bake can follow (relight.changes): empty when relit()
        can take it."""
        if not isinstance(scene, Scene):
            raise TypeError("changes() takes a core.Scene")
        return relight_checks.changes(self.fingerprint, self._transport.emitter_tris, scene)

    def relit(self, scene: Scene, progress: Progress | None = None, cancel: Cancel | None = None) -> BakeResult:
        """This bake's transport under scene's light values: its lights' power and colour,
        its sky, emission, albedo and textures; no ray is cast. scene must have the baked
        geometry, light placement and emitters (changes() lists what differs; SceneChanged
        says it). Equals a new bake of scene with the same seed, since the bake's rays follow
        the geometry alone (transport.py), with two exceptions said in docs/RELIGHT.md: new
        albedo or textures in a textured scene, and emitters turned off."""
        return from_transport(scene, self._patches, self._transport, self._settings, self.stats, self.fingerprint,
                              progress, cancel)


def from_transport(scene, patches, tr, settings, stats, fingerprint, progress=None, cancel=None):
    """A BakeResult of scene from a transport made for its geometry (a bake's, kept or read
    back by core.radiosity.stored): solved anew with scene's light values, no ray cast."""
    t0 = time.perf_counter()
    now = relight_checks.fingerprint(scene)
    reasons = relight_checks.changes(fingerprint, tr.emitter_tris, scene, now)
    if reasons:
        raise relight_checks.SceneChanged(reasons)
    tracker = Tracker(progress, cancel, (("solve", 90), ("reconstruct", 10)))
    pa, ca = patch_and_corner_albedo(scene, patches)
    # the corners' records hold the albedo their rays landed on: right while the textures
    # and the albedo are the baked ones, else each patch's own is used
    same_colours = now["colours"] == fingerprint["colours"]
    r = BakeResult(scene, patches, tr, settings, scene.albedo, scene.emission, np.ones(len(scene.lights)),
                   dict(stats, rays=0, relit=True), tracker, patch_albedo=pa, corner_albedo=ca,
                   textured=same_colours, fingerprint=fingerprint)
    r.stats["seconds"] = r.stats["solve_seconds"] = time.perf_counter() - t0
    r.stats["transport_seconds"] = 0.0
    return r


def _f32(arrays):
    return [a.astype(np.float32) for a in arrays]


def _checked_albedo(a, T, scene):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1 and a.shape == (3,):
        a = np.broadcast_to(a, (T, 3))
    if a.shape != (T, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"albedo must be finite with shape ({T}, 3)")
    return np.clip(a, 0.0, 0.999)


def _checked_emission(e, T):
    e = np.asarray(e, dtype=np.float64)
    if e.ndim == 1 and e.shape == (3,):
        e = np.broadcast_to(e, (T, 3))
    if e.shape != (T, 3) or not np.all(np.isfinite(e)) or np.any(e < 0):
        raise ValueError(f"emission must be finite, non-negative, with shape ({T}, 3)")
    return np.array(e)


def _light_scale(s, L):
    s = np.asarray(s, dtype=np.float64).reshape(-1)
    if s.size == 1:
        s = np.repeat(s, L)
    if s.shape != (L,) or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise ValueError(f"light_scale must be one factor or {L} factors, all >= 0")
    return s


def preset_patch_area(scene: Scene, cfg: BakeSettings, size: float) -> float:
    """The area of the patches the settings ask for: the scene's area over their count, or
    half the square of an explicit patch size (a right triangle of that leg). A mesh finer
    than that casts fewer gather rays a patch (transport.side_rays)."""
    if cfg.patch_size is None:
        return scene.total_area / max(int(cfg.target_patches), 1)
    return 0.5 * float(size) ** 2


STAGES = (("patches", 1), ("direct light", 15), ("form factors", 60), ("corners", 10),
          ("solve", 10), ("reconstruct", 4))


# about what a bake's stages leave freed per patch: small bakes skip handing it back (faulting
# the pages in again would cost them more than it saves, release_free)
TEMPORARY_BYTES = 200


def bake(scene: Scene, quality: str = "medium", seed: int = 0, progress: Progress | None = None,
         cancel: Cancel | None = None, **settings: Any) -> BakeResult:
    """Bake a core.Scene. Settings override the preset: patch_size, target_patches,
    rays_per_patch, light_samples, corner_light_samples, tolerance, threads, memory_limit."""
    if not isinstance(scene, Scene):
        raise TypeError("bake() takes a core.Scene")
    cfg = BakeSettings.from_quality(quality, **settings)
    tracker = Tracker(progress, cancel, STAGES)
    t0 = time.perf_counter()
    with PeakMemory() as memory:
        tracker.update("patches", 0.0, force=True)
        size = cfg.patch_size or patch_size_for(scene, cfg.target_patches)
        n = split_counts(scene, size)
        n_patches = int(np.sum(n * n))
        area = preset_patch_area(scene, cfg, size)
        cell_area = cell_areas(scene, n)
        cell_rays = transport.side_rays(cell_area, cfg.rays_per_patch, area)
        mean_rays = float(np.sum(cell_rays * n * n)) / max(n_patches, 1)
        distributed = cluster_active()
        need = estimate_bytes(n_patches, len(scene.triangles), len(scene.lights), cfg, distributed, mean_rays)
        limit = cfg.memory_limit if cfg.memory_limit is not None else available_memory()
        if need > limit:
            raise MemoryEstimateError(
                f"this bake needs about {need / 2**30:.2f} GiB ({n_patches} patches x "
                f"{cfg.rays_per_patch} rays) but only {limit / 2**30:.2f} GiB is available: "
                "use a lower quality, a larger patch size or fewer rays per patch")
        tracker.check("patches")
        caster = RayCaster(scene)
        contact = Contact(scene, caster.eps, cfg.threads, caster)
        patches = Patches(scene, size, n)
        free = free_fraction(contact, patches, cell_area=cell_area, patch_area=area)
        refined = probe_rays = 0
        if cfg.refine_gaps:
            # probes of their own, so the bake's sample sequence is the same with or without
            probe_rng = np.random.default_rng(seed + 0x6A9)
            sub, probe_rays = gap_splits(scene, caster, patches, ~interior_backs(scene), probe_rng,
                                         partly_pressed=(free > 0) & (free < 1), threads=cfg.threads,
                                         tracker=tracker)
            refined = int(np.sum(sub > 1))
            if refined:
                n_refined = int(np.sum(sub * sub))
                # a refined patch casts its cell's rays (transport.build)
                refined_rays = float(np.sum(cell_rays[patches.tri] * sub * sub)) / max(n_refined, 1)
                need = estimate_bytes(n_refined, len(scene.triangles), len(scene.lights), cfg, distributed,
                                      refined_rays)
                if need > limit:
                    raise MemoryEstimateError(
                        f"this bake needs about {need / 2**30:.2f} GiB ({n_refined} patches, {n_refined - n_patches} "
                        f"of them where surfaces nearly touch) but only {limit / 2**30:.2f} GiB is available: use a "
                        "lower quality or a larger patch size")
                patches = Patches(scene, size, n, sub)
                free = free_fraction(contact, patches, free, cell_area, area)
        patches.forget_edges()  # the contact and gap tests' float64 edges; the rays take float32 ones
        rng = np.random.default_rng(seed)
        tr, merge, corners = transport.build(scene, patches, caster, contact, free, cfg, rng, tracker, area)
        # the corners and the rays' edges: only the patches' and the gather's rays are placed with them
        patches.forget_corners()
        # each stage's temporaries, freed on the worker threads, stay with those threads' heaps
        # unless handed back: the scaling level of 258k triangles peaks at 1.37 GiB so, 1.43
        # GiB without
        release_free(TEMPORARY_BYTES * patches.count)
        tr.ray_count += probe_rays
        pa, ca = patch_and_corner_albedo(scene, patches)
        lights_on = np.ones(len(scene.lights))

        geometry = threading.Event()

        def merge_and_solve(flag):
            merge(flag)
            # the solve starts once the corners' geometry is made: the geometry's temporaries
            # and the solve's vectors at once were the bake's peak (the 1M-triangle level at
            # draft: 2136 MiB so, 1920 and 1942 MiB apart, in 103-110 s against 104)
            while not geometry.wait(0.1):
                flag.check("solve")
            return solve(tr, patches, scene, pa, scene.emission, lights_on, cfg.tolerance, cfg.max_iterations,
                         flag)

        # the merge and the solve need nothing of the corners: they run on their own thread
        # while the corners' rays are traced, and keep a core to themselves until they are
        # done: at medium the solve is the longer of the two, and corner workers on every
        # core would hold it up; a small scene's solve ends first and gives its core back (grow)
        beside = Beside(merge_and_solve)
        try:
            tr.ray_count += corners(grow=beside.done, geometry_done=geometry)
            t_rays = time.perf_counter() - t0
            solved = [beside.result(tracker, "solve")]
        finally:
            beside.stop()
        release_free(TEMPORARY_BYTES * patches.count)
        stats = dict(
            patches=patches.count,
            patch_size=size,
            refined_patches=refined,
            patches_added=int(patches.count - n_patches),
            rays=tr.ray_count,
            degenerate_triangles=scene.degenerate_count,
            transparent_triangles=scene.transparent_count,
            specular_triangles=scene.specular_count,
            active_sides=int(tr.active.sum()),
            warnings=list(scene.warnings),
            quality=quality,
            seed=seed,
        )
        stats["transport_seconds"] = t_rays  # until the last ray
        result = BakeResult(scene, patches, tr, cfg, scene.albedo, scene.emission, lights_on, stats, tracker,
                            patch_albedo=pa, corner_albedo=ca, solved=solved.pop())
        result.stats["seconds"] = time.perf_counter() - t0
        # what the solve and the reconstruction add after the last ray
        result.stats["solve_seconds"] = result.stats["seconds"] - t_rays
        result.stats["rays_per_second"] = tr.ray_count / max(result.stats["transport_seconds"], 1e-9)
        result.stats["peak_bytes"] = memory.read()
        tracker.update("reconstruct", 1.0, force=True)
        return result
