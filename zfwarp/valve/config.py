"""Scene blocks read by the valve construction: ``[valve]`` and ``[tube]``.

Values are the paper's (and the authors' files', where the paper rounds). Lengths in microns and
pressure in mmHg at the edge, as the key names say; the properties give the CGS values used inside.
Stiffnesses of anchoring targets, cross-layer springs and tube springs are given at
``stiffness_reference_n`` points around the annulus and rescaled for other N the way the authors'
files rescale them, so that a coarser N builds the same valve, only with fewer points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from zfwarp.config.parse import option
from zfwarp.config.units import CM_PER_UM, mmhg_to_dyn_cm2


@dataclass(frozen=True)
class ValveConfig:
    """Scene block ``[valve]``: design-based elasticity of a bicuspid valve."""

    n_leaflets: int = option(2, doc="number of leaflets (bicuspid, Sievers type 0; only the bicuspid open "
                             "configuration is built)", choices=(2,))
    n_circumferential: int = option(384, doc="N, points around the annulus (divisible by 2 x n_leaflets)",
                                    ge=6)
    n_radial: int | None = option(None, doc="K, points from annulus to free edge (default N/6 + 1)", ge=3)
    radius_um: float = option(181.5, doc="annulus radius r (um)", gt=0.0)
    commissure_height_um: float = option(285.0, doc="height of the commissure tops above the annulus base (um)",
                                         gt=0.0)
    post_height_fraction: float = option(0.1, doc="commissure post height hc as a fraction of r", ge=0.0, lt=1.0)
    annulus_power: float = option(3.0, doc="annulus height z = h1 2^q |x - 1/2|^q with this power q", gt=0.0)
    pressure_mmhg: float = option(0.925, doc="design pressure p across the closed valve (mmHg)", gt=0.0)
    alpha_dyn: float = option(4.13663e5, doc="alpha, maximum circumferential tension (dyn); 1.6 p / 0.00477",
                              gt=0.0)
    beta_dyn: float = option(1.42197e4, doc="beta, maximum radial tension (dyn); 0.055 p / 0.00477", gt=0.0)
    a_annulus: float = option(26.2, doc="a at the annulus (dimensionless; linear in k)", gt=0.0)
    a_free_edge: float = option(100.0, doc="a at the free edge (dimensionless)", gt=0.0)
    b: float = option(40.0, doc="b, radial spacing parameter (dimensionless)", gt=0.0)
    stretch_circ: float = option(1.15, doc="design stretch lambda* circumferential", gt=1.0)
    stretch_radial: float = option(1.54, doc="design stretch lambda* radial", gt=1.0)
    eta_circ: float = option(57.456509400487398, doc="exponential rate eta circumferential", gt=0.0)
    eta_radial: float = option(22.397200094241359, doc="exponential rate eta radial", gt=0.0)
    loaded_tolerance_dyn: float = option(1e-9, doc="the loaded solve stops when ||F||_2 is below this (dyn); "
                                         "it defines the material law, so it is converged to round-off", gt=0.0)
    open_tolerance_dyn: float = option(1e-3, doc="the open solve stops when ||F||_2 is below this (dyn), "
                                       "the authors' stop", gt=0.0)
    max_newton_iterations: int = option(40, doc="the most Newton iterations of one solve", ge=1)
    max_continuation_cuts: int = option(6, doc="times a failed pressure step may be cut (by 4)", ge=0)
    open_damping: float = option(1e-2, doc="initial weight of the grounding term of the open solve's Newton "
                                 "steps, relative to the mean stiffness (0: plain Newton)", ge=0.0)
    open_start_fraction: float = option(0.1, doc="the open solve starts at this fraction of p", ge=0.0, le=1.0)
    n_layers: int = option(3, doc="membrane layers of the FSI leaflet", ge=1)
    thickness_um: float = option(6.389, doc="total leaflet thickness t (um): layer spacing t/(n_layers-1)",
                                 ge=0.0)
    cross_layer_stiffness_dyn_cm: float = option(78.90, doc="cross-layer spring k (dyn/cm), divided by n_layers "
                                                 "per spring", ge=0.0)
    target_stiffness_dyn_cm: float = option(2.693, doc="anchoring target stiffness (dyn/cm), divided by "
                                            "n_layers per point", ge=0.0)
    stiffness_reference_n: int = option(384, doc="N at which the target and spring stiffnesses are given; "
                                        "scaled by (this / N)^2 for targets and cross-layer springs", ge=1)
    split_links: bool = option(True, doc="split links longer than 2 ds into collinear pieces")

    def __post_init__(self):
        n, nl = self.n_circumferential, self.n_leaflets
        if n % (2 * nl) != 0:
            raise ValueError(f"n_circumferential = {n}: expected a multiple of 2 x n_leaflets = {2 * nl} "
                             "(each leaflet needs an even number of columns)")
        if self.commissure_height_um <= self.post_height_fraction * self.radius_um:
            raise ValueError(f"commissure_height_um = {self.commissure_height_um!r}: the commissure tops must lie "
                             f"above the post (hc = {self.post_height_fraction * self.radius_um:g} um), or the "
                             "annulus would reach the commissures at or below its base")

    @property
    def n_each(self) -> int:
        return self.n_circumferential // self.n_leaflets

    @property
    def k_max(self) -> int:
        return self.n_radial if self.n_radial is not None else self.n_circumferential // 6 + 1

    @property
    def du(self) -> float:
        return 1.0 / self.n_circumferential

    @property
    def radius_cm(self) -> float:
        return self.radius_um * CM_PER_UM

    @property
    def post_height_cm(self) -> float:
        return self.post_height_fraction * self.radius_cm

    @property
    def h1_cm(self) -> float:
        """Height of the annulus at the commissures (the posts stand on it)."""
        return self.commissure_height_um * CM_PER_UM - self.post_height_cm

    @property
    def pressure_dyn_cm2(self) -> float:
        return mmhg_to_dyn_cm2(self.pressure_mmhg)

    @property
    def ds_cm(self) -> float:
        """Lagrangian spacing 2 pi r / N: splitting length and tube spacing."""
        return 2.0 * math.pi * self.radius_cm / self.n_circumferential

    @property
    def stiffness_scale(self) -> float:
        return (self.stiffness_reference_n / self.n_circumferential) ** 2


@dataclass(frozen=True)
class TubeConfig:
    """Scene block ``[tube]``: the cylindrical test chamber, Lagrangian."""

    z_min_cm: float = option(-0.03, doc="inlet end of the tube (cm)")
    z_max_cm: float = option(0.0975, doc="outlet end of the tube (cm)")
    n_wall_layers: int = option(3, doc="point layers through the wall, ds apart, outward from r", ge=1)
    extender_length_um: float = option(150.0, doc="inlet flow extender length (um)", ge=0.0)
    extender_extra_radius_um: float = option(50.0, doc="extra radius at the inlet, blended to 0 by a cosine (um)",
                                             ge=0.0)
    spring_k_rel_dyn: float = option(0.07678, doc="k_rel of the tube's linear springs f = k_rel (L - R)/R (dyn), "
                                     "at stiffness_reference_n, divided by the valve's n_layers per spring; "
                                     "scaled by stiffness_reference_n / N (k_rel / ds fixed)", ge=0.0)
    target_stiffness_dyn_cm: float = option(2.693, doc="target stiffness of every tube point (dyn/cm), divided "
                                            "by the valve's n_layers", ge=0.0)

    def __post_init__(self):
        if self.z_max_cm <= self.z_min_cm:
            raise ValueError(f"z_max_cm = {self.z_max_cm!r}: expected a value > z_min_cm = {self.z_min_cm!r}")
