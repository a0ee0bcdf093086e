"""Robustness conditions: their names, values, validation and per-seed draws.

The HiFi-CS paper's real test set labels every sample's lighting (dark / medium / bright), clutter
(low / medium / high) and setup. ``Conditions`` names one rendering condition per axis; its defaults
are version 1's rendering (one light rig, the brown table, perfect depth), so results measured
before conditions existed reproduce bit for bit. ``draw_conditions`` turns conditions and a seed
into the concrete parameters of one episode (light gain, colour temperature and direction, the
table material behind ``background="random"``, the camera's mount error, the sensor's exposure,
the noise streams); the sim core applies them (``TabletopWorld.apply_conditions``, the sensor models
in ``hifics_sim.rendering``; ``clutter`` goes to ``scenes.sample_scene``).

| condition | values | effect |
|---|---|---|
| ``lighting`` | ``default``, ``bright``, ``medium``, ``dark`` | key, fill and head light gain, colour temperature and key direction drawn per seed within the band |
| ``background`` | ``default``, the names in ``TABLE_MATERIALS``, ``random`` | the table top's procedural material |
| ``depth_noise`` | ``none``, ``d455`` | ``rendering.d455_depth``: axial noise, holes, 1 mm quantisation |
| ``rgb_noise`` | ``none``, ``mild``, ``strong`` | ``rendering.sensor_rgb``: exposure, white balance, shot and read noise |
| ``camera_jitter`` | ``none``, ``calibrated``, ``uncalibrated`` | the wrist camera's mount moved by up to 2 cm and 3 degrees per axis |
| ``clutter`` | ``sparse``, ``default``, ``dense`` | ``scenes.placement.CLUTTER_LAYOUTS``: placement area and gaps |

``camera_jitter``: ``calibrated`` is a pose error the agent is told about (the reported
``camera_pose`` is the true pose of the rendered image); ``uncalibrated`` is a hand-eye calibration
error (the image comes from the moved camera, the reported ``camera_pose`` stays the nominal one),
so a pipeline that back-projects depth with the reported pose grasps up to ~2 cm off. The
uncalibrated case is the robustness question; the truth stays in ``info["condition_draw"]``: the
true pose is ``obs["camera_pose"] @ info["condition_draw"]["camera_offset"]``.

Each condition draws from a stream of its own, seeded by (episode seed, condition): an episode's
lighting does not change when its background does, and the scene itself (objects, layout, query)
depends on ``clutter`` only.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from scenes.placement import CLUTTER_LAYOUTS

# Procedural table tops (``robot.table_texture`` builds each one when the model is built).
TABLE_MATERIALS = ("light-wood", "dark-wood", "white-laminate", "grey-cloth", "marble", "cardboard", "green-mat")

CONDITION_VALUES: dict[str, tuple[str, ...]] = {
    "lighting": ("default", "bright", "medium", "dark"),
    "background": ("default", *TABLE_MATERIALS, "random"),
    "depth_noise": ("none", "d455"),
    "rgb_noise": ("none", "mild", "strong"),
    "camera_jitter": ("none", "calibrated", "uncalibrated"),
    "clutter": tuple(CLUTTER_LAYOUTS),
}


@dataclass(frozen=True)
class LightingBand:
    """Per-seed ranges of one lighting value: gain on every light's intensity (1 = default),
    colour temperature (K) and the key light's elevation above the table (degrees)."""

    gain: tuple[float, float]
    kelvin: tuple[float, float]
    elevation_deg: tuple[float, float]


# Dark rooms are lit warm and low, bright ones by daylight from high up; medium spans the
# default's brightness. The dark band's gain keeps mean luminance under 0.4x the default's.
LIGHTING_BANDS = {
    "bright": LightingBand(gain=(1.25, 1.55), kelvin=(5000.0, 6500.0), elevation_deg=(65.0, 88.0)),
    "medium": LightingBand(gain=(0.75, 1.0), kelvin=(3800.0, 5500.0), elevation_deg=(50.0, 85.0)),
    "dark": LightingBand(gain=(0.18, 0.3), kelvin=(2700.0, 3500.0), elevation_deg=(35.0, 70.0)),
}
FILL_RATIO = (0.5, 1.5)  # the fill light's gain relative to the key's


@dataclass(frozen=True)
class RgbNoiseLevel:
    """Colour sensor model of one ``rgb_noise`` value (``rendering.sensor_rgb``)."""

    exposure: tuple[float, float]  # gain range, drawn log-uniformly per seed
    white_balance: float  # per-channel gain drawn in [1 - wb, 1 + wb]
    shot: float  # shot noise variance per unit signal (DN)
    read_sigma: float  # read noise (DN)


RGB_NOISE_LEVELS = {
    "mild": RgbNoiseLevel(exposure=(0.85, 1.18), white_balance=0.04, shot=0.15, read_sigma=1.5),
    "strong": RgbNoiseLevel(exposure=(0.6, 1.6), white_balance=0.1, shot=0.6, read_sigma=3.0),
}
JITTER_TRANSLATION_M = 0.02  # per camera axis
JITTER_ROTATION_DEG = 3.0  # per camera axis (rotation vector components)

_STREAM = 0x23C0  # tags the conditions' seed sequences apart from the scene streams; fixed, as every draw depends on it


def _check_value(name: str, value: object) -> None:
    if name not in CONDITION_VALUES:
        raise ValueError(f"unknown condition {name!r}; valid conditions: {', '.join(CONDITION_VALUES)}")
    if value not in CONDITION_VALUES[name]:
        raise ValueError(f"condition {name} must be one of {', '.join(CONDITION_VALUES[name])}, got {value!r}")


@dataclass(frozen=True, order=True)
class Conditions:
    """One value per condition; the defaults are version 1's rendering. Hashable and ordered, so a
    benchmark config can key results by it; ``as_dict`` is its JSON form."""

    lighting: str = "default"
    background: str = "default"
    depth_noise: str = "none"
    rgb_noise: str = "none"
    camera_jitter: str = "none"
    clutter: str = "default"

    def __post_init__(self) -> None:
        for field in fields(self):
            _check_value(field.name, getattr(self, field.name))

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, str] | Conditions | None) -> Conditions:
        """Conditions from ``{name: value}`` (missing names keep their defaults); ValueError on
        an unknown name or value, listing the valid ones."""
        return NOMINAL.updated(mapping)

    def updated(self, mapping: Mapping[str, str] | Conditions | None) -> Conditions:
        """These conditions with the names in ``mapping`` set (all of them for a ``Conditions``)."""
        if mapping is None:
            return self
        if isinstance(mapping, Conditions):
            return mapping
        if not isinstance(mapping, Mapping):
            raise ValueError(f"conditions must be a mapping of name to value, got {type(mapping).__name__}")
        for name, value in mapping.items():
            _check_value(name, value)
        return replace(self, **mapping)

    def as_dict(self) -> dict[str, str]:
        return asdict(self)

    @property
    def label(self) -> str:
        """``nominal``, or the non-default conditions as ``name=value`` joined by commas."""
        changed = [f"{k}={v}" for k, v in self.as_dict().items() if v != getattr(NOMINAL, k)]
        return ",".join(changed) or "nominal"


NOMINAL = Conditions()


def single_changes() -> list[Conditions]:
    """Nominal, then every non-default value of every condition alone (figures, timing tables)."""
    changes = [NOMINAL]
    for name, values in CONDITION_VALUES.items():
        changes += [replace(NOMINAL, **{name: value}) for value in values if value != getattr(NOMINAL, name)]
    return changes


def parse_assignments(items: Iterable[str]) -> dict[str, str]:
    """``["lighting=dark", "depth_noise=d455"]`` -> a validated ``{name: value}`` (command lines)."""
    mapping = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"a condition is written NAME=VALUE, got {item!r}")
        _check_value(name.strip(), value.strip())
        mapping[name.strip()] = value.strip()
    return mapping


@dataclass(frozen=True)
class LightingDraw:
    gain: float  # key, head light and (times fill_ratio) fill intensity relative to the default
    fill_ratio: float
    kelvin: float
    key_direction: tuple[float, float, float]  # unit vector, world frame, pointing down


@dataclass(frozen=True)
class RgbDraw:
    exposure: float
    white_balance: tuple[float, float, float]
    shot: float
    read_sigma: float


@dataclass(frozen=True)
class ConditionDraw:
    """One episode's concrete condition parameters; ``None`` fields mean "as in the default"."""

    conditions: Conditions
    seed: int
    lighting: LightingDraw | None = None
    background: str | None = None  # a ``TABLE_MATERIALS`` name
    camera_offset: tuple[tuple[float, ...], ...] | None = None  # (4, 4) camera-from-moved-camera, OpenCV axes
    rgb: RgbDraw | None = None

    @property
    def light_gain(self) -> float:
        return 1.0 if self.lighting is None else self.lighting.gain

    def sensor_rng(self, name: str, view: int) -> np.random.Generator:
        """The noise stream of sensor ``name`` (a condition) for one view of this episode."""
        return np.random.default_rng([self.seed, _STREAM, list(CONDITION_VALUES).index(name), view])

    def as_dict(self) -> dict:
        """JSON-friendly record of the drawn parameters (``info["condition_draw"]``)."""
        record = asdict(self)
        record["conditions"] = self.conditions.as_dict()
        return record


def _rng(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, _STREAM, list(CONDITION_VALUES).index(name)])


def _draw_lighting(band: LightingBand, rng: np.random.Generator) -> LightingDraw:
    elevation = np.deg2rad(rng.uniform(*band.elevation_deg))
    azimuth = rng.uniform(-np.pi, np.pi)
    direction = (np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), -np.sin(elevation))
    return LightingDraw(
        gain=float(rng.uniform(*band.gain)),
        fill_ratio=float(rng.uniform(*FILL_RATIO)),
        kelvin=float(rng.uniform(*band.kelvin)),
        key_direction=tuple(float(v) for v in direction),
    )


def _draw_camera_offset(rng: np.random.Generator) -> tuple[tuple[float, ...], ...]:
    translation = rng.uniform(-JITTER_TRANSLATION_M, JITTER_TRANSLATION_M, 3)
    rotvec = np.deg2rad(rng.uniform(-JITTER_ROTATION_DEG, JITTER_ROTATION_DEG, 3))
    angle = float(np.linalg.norm(rotvec))
    axis = rotvec / angle
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    offset = np.eye(4)
    offset[:3, :3] = np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * cross @ cross  # Rodrigues
    offset[:3, 3] = translation
    return tuple(tuple(float(v) for v in row) for row in offset)


def _draw_rgb(level: RgbNoiseLevel, rng: np.random.Generator) -> RgbDraw:
    low, high = np.log(level.exposure)
    return RgbDraw(
        exposure=float(np.exp(rng.uniform(low, high))),
        white_balance=tuple(float(v) for v in rng.uniform(1 - level.white_balance, 1 + level.white_balance, 3)),
        shot=level.shot,
        read_sigma=level.read_sigma,
    )


def draw_conditions(conditions: Conditions, seed: int) -> ConditionDraw:
    """The concrete parameters of ``conditions`` for the episode with ``seed`` (deterministic)."""
    c = conditions
    background = None
    if c.background == "random":
        background = TABLE_MATERIALS[int(_rng(seed, "background").integers(len(TABLE_MATERIALS)))]
    elif c.background != "default":
        background = c.background
    return ConditionDraw(
        conditions=c,
        seed=int(seed),
        lighting=None
        if c.lighting == "default"
        else _draw_lighting(LIGHTING_BANDS[c.lighting], _rng(seed, "lighting")),
        background=background,
        camera_offset=None if c.camera_jitter == "none" else _draw_camera_offset(_rng(seed, "camera_jitter")),
        rgb=None if c.rgb_noise == "none" else _draw_rgb(RGB_NOISE_LEVELS[c.rgb_noise], _rng(seed, "rgb_noise")),
    )


def kelvin_rgb(kelvin: float) -> np.ndarray:
    """Light colour of a black body at ``kelvin`` (Tanner Helland's fit), scaled to unit luminance
    (Rec. 709 weights), so colour temperature changes the tint but not the brightness."""
    t = kelvin / 100.0
    red = 1.0 if t <= 66 else 1.292936186 * (t - 60) ** -0.1332047592
    green = 0.390081579 * np.log(t) - 0.631841444 if t <= 66 else 1.129890861 * (t - 60) ** -0.0755148492
    blue = 1.0 if t >= 66 else (0.0 if t <= 19 else 0.543206789 * np.log(t - 10) - 1.196254089)
    rgb = np.clip([red, green, blue], 0.0, 1.0)
    return rgb / float(rgb @ [0.2126, 0.7152, 0.0722])
