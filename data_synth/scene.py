"""A sequence's world: primitives, materials, special surfaces, lighting, moving objects and camera poses."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from data_synth.raycast import Bonnet, PrimBuilder, Prims, Room
from data_synth.road import StreetGround
from data_synth.sensor import SENSORS, SensorSpec, SensorState, sensor_state
from data_synth.shading import Lighting, ShadowPolys, shadow_polygons
from data_synth.textures import Material


class MaterialTable:
    """Deduplicating list of materials; primitives store indices into it."""

    def __init__(self) -> None:
        self.items: list[Material] = []
        self._index: dict[Material, int] = {}

    def __call__(self, m: Material) -> int:
        if m not in self._index:
            self._index[m] = len(self.items)
            self.items.append(m)
        return self._index[m]


@dataclass
class Motion:
    """Per-frame centres ``(T, 3)`` and yaws ``(T,)`` of one moving primitive."""

    centre: np.ndarray
    yaw: np.ndarray


@dataclass
class Scene:
    domain: str
    weather: str
    prims: Prims
    materials: list[Material]
    poses: np.ndarray  # (T, 4, 4) camera-to-world
    lighting: Lighting
    sensor: SensorSpec
    sensor_state: SensorState
    ground: StreetGround | Material | None = None  # a street, a plain textured plane (x, z coords), or none
    room: Room | None = None
    room_materials: tuple[int, ...] = ()  # per face: floor, ceiling, x-, x+, z-, z+
    bonnet: Bonnet | None = None
    bonnet_material: Material | None = None
    motion: dict[int, Motion] = field(default_factory=dict)
    shadows: list[ShadowPolys] = field(default_factory=list)  # one per light (sun: one)
    fx_rel: float | None = None  # the sequence's own focal length (fx / W), where the domain has no single K

    @property
    def frames(self) -> int:
        return len(self.poses)

    def prims_at(self, t: int) -> Prims:
        """Primitives with moving ones placed at frame ``t``."""
        if not self.motion:
            return self.prims
        centre, yaw = self.prims.centre.copy(), self.prims.yaw.copy()
        for i, m in self.motion.items():
            centre[i], yaw[i] = m.centre[t], m.yaw[t]
        return self.prims.moved(centre, yaw)


def driving_scene(
    domain: str,
    weather: str,
    pb: PrimBuilder,
    mt: MaterialTable,
    poses: np.ndarray,
    lighting: Lighting,
    frames: int,
    rng: np.random.Generator,
    ground: StreetGround,
    motion: dict[int, Motion],
) -> Scene:
    """The finished Scene of a driving domain (street, highway): the built primitives, the domain's sensor
    and, under a shadow-casting sun, the ground shadows of the static casters.

    One place for the last step both road generators share. ``sensor_state`` draws from ``rng`` here, after
    all geometry: the order of the draws fixes the rendered data.
    """
    prims = pb.build()
    sensor = SENSORS[domain]
    scene = Scene(
        domain,
        weather,
        prims,
        mt.items,
        poses,
        lighting,
        sensor,
        sensor_state(sensor, frames, rng),
        ground=ground,
        motion=motion,
    )
    if lighting.shadows:
        scene.shadows = [
            shadow_polygons(prims, sun=np.asarray(lighting.sun), penumbra=0.015, only=~prims.moving)
        ]
    return scene


def add_car(
    pb: PrimBuilder,
    mt: MaterialTable,
    rng: np.random.Generator,
    x: float,
    z: float,
    yaw: float,
    paints: tuple[Material, ...],
    glass: Material,
    moving: bool = False,
) -> tuple[int, int, float]:
    """A car: body box + cabin box. Returns (body index, cabin index, cabin offset along the car's axis)."""
    L, Wd, Hb = rng.uniform(3.9, 4.7), rng.uniform(1.7, 1.9), rng.uniform(0.75, 0.95)
    paint = paints[int(rng.integers(len(paints)))]
    tint = tuple(rng.uniform(0.85, 1.15, 3))
    hy = Hb / 2 + 0.12
    # v offset: the body's bottom (local y = +hy) lands on the paint tile's bottom edge (its dark wheel band)
    v_off = -hy + paint.size * np.ceil(hy / paint.size)
    body = pb.box(
        (x, -hy, z),
        (Wd / 2, hy, L / 2),
        yaw,
        material=mt(paint),
        tint=tint,
        uv_offset=(float(rng.uniform(0, 4)), float(v_off)),
        moving=moving,
    )
    cl, ch = L * rng.uniform(0.45, 0.6), rng.uniform(0.45, 0.6)
    off = rng.uniform(-0.3, 0.1) * L / 2
    cx, cz = x + off * np.sin(yaw), z + off * np.cos(yaw)
    cab = pb.box(
        (cx, -Hb - 0.24 - ch / 2, cz),
        (Wd / 2 * 0.88, ch / 2, cl / 2),
        yaw,
        material=mt(glass),
        uv_offset=tuple(rng.uniform(0, 2, 2)),
        moving=moving,
    )
    return body, cab, off
