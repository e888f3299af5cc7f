"""The configuration schema: every field with its unit, its default and its limits.

This module only declares data; loading, merging and error reporting live in
`oceanwarp.config`. Units are written in square brackets in each description; the
README's configuration reference is generated from these descriptions.

Conventions: Y is up, the sea surface rests at y = 0. Directions in the horizontal
plane are angles measured from +X toward +Z, in degrees.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

# Every scalar field is strict: a bool is not an integer (`width: true` is an error, not
# 1), a string is not a number (`height: "90"`) nor a bool (`capillary: "yes"`), and a
# float is not an integer (`resolution: 64.0`). Floats still accept integers
# (`patch_size: 400`). Tuples still accept YAML lists and enums their names.
Vec3 = tuple[StrictFloat, StrictFloat, StrictFloat]
RGB = tuple[
    Annotated[StrictFloat, Field(ge=0.0)],
    Annotated[StrictFloat, Field(ge=0.0)],
    Annotated[StrictFloat, Field(ge=0.0)],
]


def _integer_only(value):
    """Before a Literal of integers: pydantic compares by equality, so 8.0 and True
    would pass as 8 and 1; only real integers may."""
    if not isinstance(value, int) or isinstance(value, bool):
        raise PydanticCustomError("int_type", "Input should be a valid integer")
    return value


IntChoice = BeforeValidator(_integer_only)


class Strict(BaseModel):
    """Base: unknown keys are errors, NaN is rejected, fields are assigned once."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def F(default, description: str, **kw):
    """A field with a default and a description carrying its unit."""
    return Field(default, description=description, **kw)


# --------------------------------------------------------------------------- ocean


class SpectrumType(StrEnum):
    phillips = "phillips"
    pierson_moskowitz = "pierson_moskowitz"
    jonswap = "jonswap"
    tma = "tma"


class Spreading(StrEnum):
    cos2 = "cos2"
    mitsuyasu = "mitsuyasu"
    hasselmann = "hasselmann"
    donelan_banner = "donelan_banner"


class Swell(Strict):
    enabled: StrictBool = F(False, "Add a narrow long-period swell component.")
    height: StrictFloat = F(1.0, "Significant wave height of the swell [m].", ge=0.0, le=30.0)
    period: StrictFloat = F(12.0, "Peak period of the swell [s].", gt=1.0, le=30.0)
    direction: StrictFloat = F(30.0, "Direction the swell travels toward [deg].", ge=-360, le=360)
    spread: StrictFloat = F(
        24.0, "Mitsuyasu cos-2s spreading exponent s of the swell [1]; larger is narrower.",
        gt=0.0, le=200.0,
    )
    gamma: StrictFloat = F(5.0, "JONSWAP peak enhancement of the swell [1].", ge=1.0, le=10.0)


class Spectrum(Strict):
    type: SpectrumType = F(SpectrumType.jonswap, "Empirical wave spectrum.")
    wind_speed: StrictFloat = F(10.0, "Wind speed at 10 m above the sea [m/s].", ge=0.0, le=60.0)
    wind_direction: StrictFloat = F(
        0.0, "Direction the wind blows toward [deg], from +X toward +Z.", ge=-360, le=360
    )
    fetch: StrictFloat = F(300.0, "Fetch, the distance over which the wind blows [km].", gt=0.0,
                     le=20000.0)
    gamma: StrictFloat = F(3.3, "JONSWAP/TMA peak enhancement factor gamma [1].", ge=1.0, le=10.0)
    sigma_a: StrictFloat = F(0.07, "JONSWAP peak width below the peak [1].", gt=0.0, le=1.0)
    sigma_b: StrictFloat = F(0.09, "JONSWAP peak width above the peak [1].", gt=0.0, le=1.0)
    spreading: Spreading = F(Spreading.hasselmann, "Directional spreading function.")
    spread: StrictFloat = F(
        10.0, "Mitsuyasu cos-2s exponent s, used when spreading is mitsuyasu [1].",
        gt=0.0, le=200.0,
    )
    against_wind: StrictFloat = F(
        1.0,
        "Factor on the energy of waves travelling against the wind (|angle| > 90 deg) "
        "[1]; 0 removes them, 1 keeps the spreading function as published.",
        ge=0.0, le=1.0,
    )
    small_wave_cutoff: StrictFloat = F(
        0.0, "Phillips small-wave cut-off length l, factor exp(-k^2 l^2) [m].", ge=0.0, le=10.0
    )
    phillips_amplitude: StrictFloat = F(
        1.0e-3, "Phillips spectrum constant A, used by type phillips only [1].",
        gt=0.0, le=1.0,
    )
    swell: Swell = Field(default_factory=Swell, description="Optional swell component.")


class Foam(Strict):
    threshold: StrictFloat = F(
        0.65, "Jacobian below which the surface is breaking and foam forms [1] (each "
        "cascade's own Jacobian).", ge=-2.0, le=2.0
    )
    softness: StrictFloat = F(0.15, "Width of the Jacobian ramp from no foam to full foam [1].",
                        gt=0.0, le=2.0)
    decay: StrictFloat = F(2.0, "Time constant over which foam fades [s].", gt=0.0, le=60.0)
    window: StrictFloat = F(
        3.0, "How far back in time breaking still leaves foam [s]; frames are independent.",
        ge=0.0, le=30.0,
    )
    window_samples: StrictInt = F(
        4, "Past times sampled inside the window per frame [1].", ge=1, le=32
    )
    coverage: StrictFloat = F(1.0, "Multiplier on foam coverage [1].", ge=0.0, le=10.0)


class OceanModel(StrEnum):
    fft = "fft"
    noise = "noise"


class Noise(Strict):
    """The seed's first wave source: drifting Perlin layers, some shaped by a sine."""

    octaves: StrictInt = F(5, "Number of noise layers [1].", ge=1, le=12)
    amplitude: StrictFloat = F(0.8, "Height of the first layer [m].", ge=0.0, le=50.0)
    wavelength: StrictFloat = F(40.0, "Feature size of the first layer [m].", gt=0.0, le=10000.0)
    speed: StrictFloat = F(1.5, "Drift speed of the first layer [m/s].", ge=0.0, le=100.0)
    lacunarity: StrictFloat = F(2.03, "Wavelength ratio between successive layers [1].", gt=1.0,
                          le=4.0)
    gain: StrictFloat = F(0.42, "Amplitude ratio between successive layers [1].", gt=0.0, le=1.0)
    sine_layers: StrictInt = F(2, "How many of the first layers are shaped by a sine [1].", ge=0,
                         le=12)


def _is_power_of_two(n: int) -> bool:
    return n > 0 and (n & (n - 1)) == 0


class Ocean(Strict):
    model: OceanModel = F(OceanModel.fft, "Wave source: fft (Tessendorf) or noise (seed).")
    resolution: StrictInt = F(256, "FFT grid size N per side of each patch [samples].")
    patch_size: StrictFloat = F(400.0, "Side of the largest (first) patch [m].", gt=0.0,
                                le=100000.0)
    cascades: StrictInt = F(3, "Number of patches of decreasing size, summed [1].", ge=1, le=4)
    cascade_ratio: StrictFloat = F(
        7.3, "Size ratio between successive cascade patches [1] (non-integer hides tiling).",
        gt=1.5, le=64.0,
    )
    depth: StrictFloat = F(math.inf, "Water depth [m]; .inf is deep water.", gt=0.0,
                     allow_inf_nan=True)
    choppiness: StrictFloat = F(1.0, "Horizontal displacement factor lambda [1].", ge=0.0, le=5.0)
    amplitude_scale: StrictFloat = F(1.0, "Artistic multiplier on wave heights [1].", ge=0.0,
                               le=10.0)
    gravity: StrictFloat = F(9.81, "Gravitational acceleration [m/s^2].", gt=0.0, le=100.0)
    capillary: StrictBool = F(False, "Add the capillary term (sigma/rho) k^3 to the dispersion.")
    surface_tension: StrictFloat = F(
        7.28e-5, "Surface tension over density sigma/rho for the capillary term [m^3/s^2].",
        ge=0.0, le=1.0,
    )
    loop_period: StrictFloat = F(
        0.0, "Period after which the ocean repeats exactly [s]; 0 disables looping.",
        ge=0.0, le=100000.0,
    )
    spectrum: Spectrum = Field(default_factory=Spectrum, description="The sea state.")
    foam: Foam = Field(default_factory=Foam, description="Whitecaps from the Jacobian.")
    noise: Noise = Field(default_factory=Noise, description="Used when model is noise.")

    @field_validator("resolution")
    @classmethod
    def _power_of_two(cls, v: int) -> int:
        if not (_is_power_of_two(v) and 16 <= v <= 4096):
            raise ValueError(f"must be a power of two between 16 and 4096, got {v}")
        return v


# --------------------------------------------------------------------------- camera


class Interpolation(StrEnum):
    linear = "linear"
    smooth = "smooth"


class CameraKey(Strict):
    time: StrictFloat = F(0.0, "Time of this key [s].", ge=-1e6, le=1e6)
    position: Vec3 | None = F(None, "Camera position at this key [m].")
    look_at: Vec3 | None = F(None, "Point looked at, at this key [m].")
    fov: StrictFloat | None = F(None, "Vertical field of view at this key [deg].", gt=0.0, lt=180.0)


class Camera(Strict):
    position: Vec3 = F((0.0, 6.0, 0.0), "Eye position [m], Y up.")
    look_at: Vec3 | None = F((0.0, 2.0, -100.0), "Point the camera looks at [m].")
    yaw: StrictFloat | None = F(
        None, "Heading [deg] from +X toward +Z; with pitch, used instead of look_at.",
        ge=-360, le=360,
    )
    pitch: StrictFloat = F(0.0, "Elevation of the view direction [deg], used with yaw.", ge=-90,
                     le=90)
    roll: StrictFloat = F(0.0, "Roll about the view direction [deg].", ge=-180, le=180)
    fov: StrictFloat = F(50.0, "Vertical field of view [deg].", gt=0.0, lt=180.0)
    keys: list[CameraKey] = F([], "Keyframes over time; fields omitted keep the base value.")
    interpolation: Interpolation = F(Interpolation.smooth, "Interpolation between keys.")

    @model_validator(mode="after")
    def _check(self):
        if self.yaw is None and self.look_at is not None:
            d = [a - b for a, b in zip(self.look_at, self.position, strict=True)]
            if math.sqrt(sum(x * x for x in d)) < 1e-6:
                raise ValueError("look_at must differ from position")
        times = [k.time for k in self.keys]
        if times != sorted(times):
            raise ValueError("keys must be in increasing time order")
        return self


# --------------------------------------------------------------------------- light


class Sun(Strict):
    elevation: StrictFloat = F(30.0, "Sun elevation above the horizon [deg].", ge=-90.0, le=90.0)
    azimuth: StrictFloat = F(
        -90.0, "Sun azimuth [deg] from +X toward +Z (-90 is straight ahead of the default "
        "camera, which looks toward -Z).", ge=-360, le=360,
    )
    temperature: StrictFloat = F(5778.0, "Blackbody temperature of the sun's colour for "
                                 "sky.model: preetham [K] (the physical sun is the ASTM "
                                 "G-173 spectrum through the atmosphere).",
                           ge=1000.0, le=40000.0)
    intensity: StrictFloat = F(1.0, "Sun irradiance multiplier [relative].", ge=0.0, le=1000.0)
    angular_diameter: StrictFloat = F(0.53, "Apparent diameter of the sun disk [deg].", gt=0.0,
                                le=20.0)


class SkyModelType(StrEnum):
    physical = "physical"
    preetham = "preetham"


PREETHAM_FOG_DENSITY = 2.0e-5
"""The Preetham model's aerial perspective extinction when sky.fog_density is null [1/m]."""
PREETHAM_TURBIDITY = 2.5
"""The Preetham model's turbidity when sky.turbidity is null [1]."""


_PREETHAM_ONLY = {
    "turbidity": "the physical sky's aerosol load is sky.aerosol (visibility [km]; about "
                 "turbidity 2.5 -> 30, 4 -> 15.4, 6 -> 9.4, 8 -> 6.8)",
    "fog_density": "the physical sky's haze is set by sky.aerosol (visibility [km]), and "
                   "sky.aerial_perspective: false turns it off",
}
"""The Preetham model's keys, and what does their job under the physical sky."""


class Sky(Strict):
    model: SkyModelType = F(
        SkyModelType.physical, "Sky model: physical (spectral Rayleigh, Mie and ozone "
        "atmosphere with multiple scattering, Hillaire 2020) or preetham (the 1999 fit).")
    turbidity: StrictFloat | None = F(
        None, "Preetham turbidity [1] (2 clear, 10 hazy) of sky.model: preetham; null is "
        "2.5. The physical sky's aerosol load is sky.aerosol.", ge=1.7, le=10.0)
    aerosol: StrictFloat = F(
        30.0, "Aerosol load of the physical model as the meteorological visibility at sea "
        "level [km] (Koschmieder, 550 nm): 10 hazy, 30 clear (about Preetham turbidity "
        "2.5), 100 very clear; at most 320 (air without aerosols).", gt=0.0, le=320.0)
    ozone: StrictFloat = F(300.0, "Ozone column of the physical model [Dobson units].",
                           ge=0.0, le=1000.0)
    altitude: StrictFloat = F(0.0, "Altitude of the scene's sea level above the planet's "
                              "surface for the physical model [m] (the camera's height "
                              "adds to it).", ge=0.0, le=50000.0)
    ground_albedo: StrictFloat = F(0.08, "Albedo of the ground (the sea) under the physical "
                                   "atmosphere [1] (its multiple scattering and the HDRI's "
                                   "lower half).", ge=0.0, le=1.0)
    aerial_perspective: StrictBool = F(True, "Aerial perspective: in-scattering and "
                                       "extinction of the air between the eye and the sea or "
                                       "objects.")
    intensity: StrictFloat = F(1.0, "Sky radiance multiplier [relative].", ge=0.0, le=1000.0)
    fog_density: StrictFloat | None = F(
        None, "Aerial perspective extinction toward the horizon of the preetham model "
        "[1/m]; null is 2e-5. The physical model's haze comes from sky.aerosol.",
        ge=0.0, le=1.0,
    )

    @field_validator("turbidity", "fog_density")
    @classmethod
    def _preetham_only(cls, value, info):
        """The Preetham model's own keys do nothing under the physical sky: an error that
        names the key that does the job there."""
        if value is not None and info.data.get("model") == SkyModelType.physical:
            raise ValueError("only for sky.model: preetham; "
                             + _PREETHAM_ONLY[info.field_name])
        return value


# --------------------------------------------------------------------------- water


class Water(Strict):
    ior: StrictFloat = F(1.333, "Index of refraction of water [1].", ge=1.0, le=3.0)
    roughness: StrictFloat = F(
        0.05, "Beckmann roughness alpha of the slopes finer than the wave spectrum holds "
        "(capillaries beyond its gravity-capillary cut), isotropic, added to the spectrum's "
        "unresolved slopes: per-axis slope variance alpha^2 / 2 [1].", ge=0.0, le=1.0)
    absorption: RGB | None = F(
        None,
        "Beer-Lambert absorption per channel [1/m], an override; null computes it from "
        "the spectral absorption of pure water (Pope and Fry 1997), the particles and "
        "CDOM of water.chlorophyll (optics.water_medium) with colour-science.",
    )
    chlorophyll: StrictFloat = F(
        0.05, "Chlorophyll a concentration of the (Case 1) water body [mg/m^3]: its "
        "absorption (Bricaud et al. 1998) and scattering (Morel and Maritorena 2001) on top "
        "of pure sea water's; 0 is pure sea water, 0.03-0.1 the clear open ocean, 1-10 "
        "productive coastal water.", ge=0.0, le=100.0,
    )
    cdom_ratio: StrictFloat = F(
        0.2, "Yellow substance (CDOM) absorption at 440 nm as a fraction of the particles' "
        "a_p(440), spectral slope 0.014 /nm (Morel and Maritorena 2001) [1].",
        ge=0.0, le=10.0,
    )
    scatter_color: RGB = F(
        (0.02, 0.09, 0.08), "Colour Css of the artistic Atlas scattering terms (water.sss_*), "
        "added on top of the physical body of water.chlorophyll [1]."
    )
    sss_crest: StrictFloat = F(
        0.0, "Artistic crest back-scatter strength k1 (Atlas 2019), on top of the physical "
        "body; 0 (off) by default [1].", ge=0.0, le=100.0,
    )
    sss_view: StrictFloat = F(
        0.0, "Artistic view-facing scatter strength k2 (Atlas 2019), on top of the physical "
        "body; 0 (off) by default [1].", ge=0.0, le=100.0,
    )
    sss_ambient: StrictFloat = F(
        0.0, "Artistic sun-facing ambient scatter strength k3 (Atlas 2019), on top of the "
        "physical body; 0 (off) by default [1].", ge=0.0, le=100.0,
    )
    sss_crest_power: StrictInt = F(
        4, "Exponent of the toward-sun term max(0, l.-v) in the crest scattering [1].",
        ge=0, le=16,
    )
    sss_back_power: StrictInt = F(
        3, "Exponent of the back-lighting term (0.5 - 0.5 l.n) in the crest scattering [1].",
        ge=0, le=16,
    )
    sss_view_power: StrictInt = F(
        2, "Exponent of max(0, v.n) in the view-facing scattering [1].", ge=0, le=16
    )
    sss_height_scale: StrictFloat = F(
        0.25, "Wave height that gives full crest scattering [m^-1 factor on height].",
        ge=0.0, le=100.0,
    )
    seabed_albedo: RGB = F(
        (0.35, 0.32, 0.25), "Albedo of the Lambertian seabed seen through shallow water "
        "(used when ocean.depth is finite; the default is wet sand) [1]."
    )
    foam_color: RGB = F((0.9, 0.9, 0.88), "Albedo of foam [1].")
    foam_roughness: StrictFloat = F(0.9, "Roughness of foam [1].", ge=0.0, le=1.0)
    foam_diffuse_roughness: StrictFloat = F(
        0.0, "Oren-Nayar roughness sigma of foam's diffuse lobe (EON); 0 is Lambert [1].",
        ge=0.0, le=1.0)
    shadows: StrictBool = F(True, "Scene objects cast shadows on the water.")


# --------------------------------------------------------------------------- scene


class ObjectShape(StrEnum):
    sphere = "sphere"
    box = "box"
    capsule = "capsule"


class Material(Strict):
    albedo: RGB = F((0.8, 0.2, 0.1), "Base colour [1].")
    roughness: StrictFloat = F(0.4, "Perceptual roughness [1].", ge=0.0, le=1.0)
    metallic: StrictFloat = F(0.0, "Metalness [1].", ge=0.0, le=1.0)
    diffuse_roughness: StrictFloat = F(
        0.0, "Oren-Nayar roughness sigma of the diffuse lobe (energy-preserving, EON; "
        "OpenPBR's base_diffuse_roughness), apart from the specular roughness; 0 is "
        "Lambert [1].", ge=0.0, le=1.0)


class SceneObject(Strict):
    shape: ObjectShape = F(ObjectShape.sphere, "Signed-distance primitive.")
    position: Vec3 = F((0.0, 0.0, -30.0), "Centre [m] (y is ignored when float is true).")
    size: Vec3 = F(
        (1.0, 1.0, 1.0),
        "Sphere: radius in x; box: half extents; capsule: radius in x, half length in y [m].",
    )
    rotation: Vec3 = F((0.0, 0.0, 0.0), "Euler rotation XYZ [deg].")
    draft: StrictFloat = F(0.0, "How far the centre sits below the surface when floating [m].",
                     ge=-100.0, le=100.0)
    material: Material = Field(default_factory=Material, description="Surface material.")
    # In this class body the name `float` is this field (annotations above use StrictFloat).
    float: StrictBool = F(False, "Ride the waves: placed at the ocean height, tilted to its "
                          "normal.")

    @field_validator("size")
    @classmethod
    def _positive(cls, v):
        if any(x <= 0 for x in v):
            raise ValueError(f"every size component must be > 0, got {list(v)}")
        return v


class Scene(Strict):
    objects: list[SceneObject] = F([], "Spheres, boxes and capsules in the scene.")


# --------------------------------------------------------------------------- render


class Tonemap(StrEnum):
    aces = "aces"
    agx = "agx"
    none = "none"


class Filter(StrEnum):
    box = "box"
    gaussian = "gaussian"


class ExrCompression(StrEnum):
    """OpenEXR's compression methods (`render.exr_compression`): none, rle, zips, zip,
    piz and pxr24 keep the half-float pixels exactly; b44, b44a, dwaa and dwab are lossy."""

    none = "none"
    rle = "rle"
    zips = "zips"
    zip = "zip"
    piz = "piz"
    pxr24 = "pxr24"
    b44 = "b44"
    b44a = "b44a"
    dwaa = "dwaa"
    dwab = "dwab"


class Integrator(StrEnum):
    """Light transport of a render (`render.integrator`): the shading approximations of
    `oceanwarp.render.renderer`, or the Monte Carlo path tracer of
    `oceanwarp.render.reference` that they are held to."""

    fast = "fast"
    reference = "reference"


class RenderPass(StrEnum):
    """EXR layers written beside the beauty (`render.passes`; channels in
    `oceanwarp.render.passes.PASSES`). The light passes sum to the beauty."""

    sky = "sky"
    reflection = "reflection"
    specular = "specular"
    transmission = "transmission"
    foam = "foam"
    objects = "objects"
    fog = "fog"
    depth = "depth"
    position = "position"
    normal = "normal"
    motion = "motion"
    foam_coverage = "foam_coverage"
    object_id = "object_id"
    samples = "samples"


def _ocio_check(check, *args):
    """Run a `oceanwarp.util.ocio` name check; its OcioError is the field's error."""
    from oceanwarp.util import ocio

    try:
        return check(ocio, *args)
    except ocio.OcioError as e:
        raise ValueError(str(e)) from None


class Ocio(Strict):
    """The OpenColorIO display transform of the PNG frames (README, Colour)."""

    config: StrictStr | None = F(
        "ocio://studio-config-latest", "OCIO config [name or path]: a built-in one "
        "(ocio://studio-config-latest, "
        "ocio://cg-config-latest) or a config.ocio file (a relative path is relative to "
        "the YAML file that sets it, or to the working directory when given with --set); "
        "null: no OCIO, oceanwarp's built-in approximations of render.tonemap.")
    display: StrictStr | None = F(
        None, "OCIO display [name in the config]; null: the config's default display "
        "(sRGB - Display in the studio config).")
    view: StrictStr | None = F(
        None, "OCIO view of the display [name in the config]; null: the view render.tonemap "
        "names (aces: ACES 2.0 - SDR 100 nits (Rec.709), none: Un-tone-mapped or Standard, "
        "agx: AgX, else the built-in AgX approximation).")
    look: StrictStr = F("", "OCIO looks applied before the view [names, comma-separated]; "
                        "empty: none.")
    lut_size: Annotated[Literal[0, 17, 33, 65, 129], IntChoice] = F(
        65, "Lattice points per axis of the 3D LUT the OCIO transform is baked into "
        "(tetrahedral, log2 shaper) [1]; 0: OCIO on every pixel (exact, about 100x slower).")

    @field_validator("config")
    @classmethod
    def _config_loads(cls, v):
        if v is not None:
            _ocio_check(lambda o: o.load(v))
        return v

    @field_validator("display", "view", "look")
    @classmethod
    def _names_exist(cls, v, info):
        if "config" not in info.data or not v:
            return v  # the config failed already, or nothing named
        config = info.data["config"]
        if config is None:
            raise ValueError(f"needs render.ocio.config (no OCIO config: the built-in "
                             f"tonemaps), got {v!r}")
        if info.field_name == "display":
            return _ocio_check(lambda o: o.check_display(config, v))
        if info.field_name == "look":
            return _ocio_check(lambda o: o.check_look(config, v))
        if "display" not in info.data:
            return v
        display = info.data["display"] or _ocio_check(lambda o: o.default_display(config))
        return _ocio_check(lambda o: o.check_view(config, display, v))


class Render(Strict):
    width: StrictInt = F(1280, "Image width [px].", ge=1, le=16384)
    height: StrictInt = F(720, "Image height [px].", ge=1, le=16384)
    samples: StrictInt = F(1, "Samples per pixel [1]; with render.adaptive the most a pixel "
                           "gets.", ge=1, le=1024)
    adaptive: StrictBool = F(True, "Adaptive sampling: every pixel is shaded once at its "
                             "centre, and only pixels where that image is not smooth (see "
                             "render.adaptive_threshold) or a neighbour sees another object "
                             "get all render.samples samples; false samples every pixel "
                             "alike.")
    adaptive_threshold: StrictFloat = F(
        0.008, "Largest difference between a pixel's tonemapped luminance sqrt(y / (1 + y)) "
        "(y the exposed luminance) and the mean of its 8 neighbours' that adaptive sampling "
        "leaves at one sample [1]; 0 refines every pixel.", ge=0.0, le=1.0)
    filter: Filter = F(Filter.box, "Pixel reconstruction filter.")
    filter_width: StrictFloat = F(1.0, "Gaussian filter standard deviation [px].", gt=0.0, le=4.0)
    exposure: StrictFloat = F(0.0, "Exposure over a sunny-16 daylight camera (EV100 = 15, about "
                        "+1.7 EV on the sky model's units), so 0 exposes a sunlit sea [EV].",
                        ge=-20.0, le=20.0)
    tonemap: Tonemap = F(Tonemap.aces, "Display tonemap, a short name for an OCIO view of "
                         "render.ocio (see render.ocio.view).")
    ocio: Ocio = Field(default_factory=Ocio, validate_default=True,
                       description="OpenColorIO display transform.")
    png_bits: Annotated[Literal[8, 16], IntChoice] = F(8, "Bit depth of display PNG frames [bit].")
    png_compression: StrictInt = F(
        1, "zlib level of display PNG frames, 0 (none, fastest) to 9 (smallest) [1]; "
        "lossless at every level. A 1080p frame writes in about 60 ms at 1, 280 ms at 6.",
        ge=0, le=9)
    exr_compression: ExrCompression = F(
        ExrCompression.zip, "OpenEXR compression of the linear frames: zip (default), none, "
        "rle, zips, piz and pxr24 keep every half-float value; b44, b44a, dwaa and dwab are "
        "lossy (dwab: a 1080p sea in about a quarter of zip's 2.4 MB, within 1.4 % of the "
        "brightest pixel).")
    max_distance: StrictFloat = F(20000.0, "Far limit of the ray march [m].", gt=0.0, le=1e7)
    max_steps: StrictInt = F(160, "Ray march step limit [1].", ge=8, le=10000)
    march_safety: StrictFloat = F(
        0.8, "Largest fraction of the height gap that one march step may close, given the "
        "local slope and the frame's curvature bound [1].", gt=0.0, le=1.0)
    refine_steps: StrictInt = F(8, "Bisection/false-position steps after bracketing [1].", ge=0,
                          le=64)
    crest_tolerance: StrictFloat = F(
        1.0, "How far a far, grazing ray may pass into a wave crest without stopping, in "
        "pixel footprints at its distance [px]: larger is faster, 0 is exact.",
        ge=0.0, le=8.0)
    displacement_iterations: StrictInt = F(
        3, "Fixed-point steps inverting the choppy displacement [1].", ge=0, le=16
    )
    march_cascades: StrictInt = F(
        2, "Cascades used while marching (shading uses all) [1].", ge=1, le=4
    )
    normal_filter: StrictFloat = F(
        1.0, "Growth of the shading normal footprint with distance [1].", ge=0.0, le=100.0
    )
    integrator: Integrator = F(
        Integrator.fast, "Light transport: fast (the shading approximations) or reference "
        "(the unbiased Monte Carlo path tracer, render/reference.py; beauty only, slow; "
        "README, Reference integrator).")
    reference_samples: StrictInt = F(
        64, "Paths per pixel of the reference integrator (replaces render.samples there) [1].",
        ge=1, le=1_000_000)
    reference_bounces: StrictInt = F(
        256, "Most scattering events (interface, volume, seabed, foam, object) of one "
        "reference path [1]. Russian roulette (unbiased) ends paths after 3 events; the cap "
        "only bounds the loop: at 256 the light of longer paths is below 1e-5 of the water "
        "body (measured; at 16 it cut 15-20 % of a Chl 1 body).", ge=1, le=1024)
    reference_seed: StrictInt = F(
        0, "Seed of the reference integrator's random numbers [1]: the same seed gives "
        "the same image.", ge=0, le=2**31 - 1)
    passes: list[RenderPass] = F(
        [], "EXR layers beside the beauty [names]: light passes sky, reflection, specular, "
        "transmission, foam, objects, fog (they sum to the beauty) and data passes depth, "
        "position, normal, motion, foam_coverage, object_id, samples; see README, Render "
        "passes.")

    @field_validator("ocio")
    @classmethod
    def _tonemap_view(cls, v: Ocio, info):
        """A config without the view ``render.tonemap`` names is an error here."""
        if "tonemap" in info.data and v.config is not None and v.view is None:
            _ocio_check(lambda o: o.resolve(v.config, v.display, v.view, v.look,
                                            info.data["tonemap"].value))
        return v

    @field_validator("passes")
    @classmethod
    def _passes_once(cls, v: list) -> list:
        twice = sorted({p.value for p in v if v.count(p) > 1})
        if twice:
            raise ValueError(f"listed more than once: {', '.join(twice)}")
        return v

    @field_validator("passes")
    @classmethod
    def _passes_fast_only(cls, v: list, info) -> list:
        if v and info.data.get("integrator") == Integrator.reference:
            raise ValueError("render passes need render.integrator: fast (the reference "
                             "integrator renders the beauty only)")
        return v


# --------------------------------------------------------------------------- time, output


class Animation(Strict):
    fps: StrictFloat = F(24.0, "Frames per second [1/s].", gt=0.0, le=1000.0)
    start: StrictFloat = F(0.0, "Time of frame 0 [s].", ge=-1e6, le=1e6)
    frames: StrictInt = F(1, "Number of frames; frame i is at time start + i/fps [1].", ge=1,
                    le=1_000_000)


class Output(Strict):
    dir: StrictStr = F("out/default", "Output folder, relative to the working directory.")
    name: StrictStr = F("frame", "File name stem: frames are NAME.####.exr and NAME.####.png.",
                  min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    exr: StrictBool = F(True, "Write linear half-float EXR frames.")
    png: StrictBool = F(True, "Write display-referred PNG frames.")


class Regress(Strict):
    """Per-case regression settings (see `oceanwarp regress`).

    Defaults calibrated by `python bench/bench_regress.py --calibrate`: renders are
    bit-identical on one machine; FMA contraction (a stand-in for another CPU) moves
    under 0.75 % of pixels by more than 1e-4, while the smallest real changes
    (roughness +0.02, sun 1 deg, one frame, choppiness +0.1, another seed) move 5 %
    to 30 % or more. Comparisons use 16-bit display-encoded frames.
    """

    frames: StrictStr | None = F(None, "Frames compared, START:END[:STEP]; null = all.")
    ssim_mean: StrictFloat = F(0.999, "Minimum mean SSIM of a frame [1].", ge=0.0, le=1.0)
    ssim_floor: StrictFloat = F(0.90, "SSIM below which a pixel counts as bad [1].", ge=-1.0,
                          le=1.0)
    ssim_bad_fraction: StrictFloat = F(0.001, "Largest allowed fraction of bad SSIM pixels [1].",
                                 ge=0.0, le=1.0)
    abs_fail: StrictFloat = F(1e-4, "Per-pixel absolute difference that counts as failing [1].",
                        ge=0.0, le=1.0)
    abs_fail_fraction: StrictFloat = F(0.02, "Largest allowed fraction of failing pixels [1].",
                                 ge=0.0, le=1.0)
    abs_hard: StrictFloat = F(0.25, "Any pixel differing more than this fails the frame [1].",
                        ge=0.0, le=1.0)
    outlier_level: StrictFloat = F(
        0.004, "Per-pixel difference above which a pixel is an outlier (one 8-bit code) [1].",
        ge=0.0, le=1.0)
    outlier_cluster: StrictInt = F(
        3, "Largest 8-connected group of outlier pixels that counts as isolated [px].",
        ge=1, le=1_000_000)
    outlier_pixels: StrictInt | None = F(
        96, "Isolated outlier pixels per frame that the SSIM, abs_fail and FLIP rules "
        "ignore (judged as the golden's; more fails the frame) [px]; null = rule off.",
        ge=0, le=1_000_000_000)
    flip_mean: StrictFloat | None = F(
        None, "Largest allowed mean FLIP of a frame, NVIDIA's perceptual difference of "
        "the display frames from 0 (identical) to 1 [1] mean FLIP; null = rule off "
        "(FLIP is still measured and reported).", ge=0.0, le=1.0)


class Config(Strict):
    seed: StrictInt = F(1, "Random seed of the ocean [1].", ge=0, le=2**63 - 1)
    ocean: Ocean = Field(default_factory=Ocean, description="The simulated sea.")
    camera: Camera = Field(default_factory=Camera, description="The view.")
    sun: Sun = Field(default_factory=Sun, description="Direct light.")
    sky: Sky = Field(default_factory=Sky, description="Sky dome and aerial perspective.")
    water: Water = Field(default_factory=Water, description="Optical properties of water.")
    scene: Scene = Field(default_factory=Scene, description="Objects in the water.")
    render: Render = Field(default_factory=Render, description="Image settings.")
    animation: Animation = Field(default_factory=Animation, description="Timing.")
    output: Output = Field(default_factory=Output, description="Where frames go.")
    regress: Regress = Field(default_factory=Regress, description="Regression thresholds.")

    def frame_time(self, frame: int) -> float:
        """Time of frame `frame` [s]."""
        return self.animation.start + frame / self.animation.fps
