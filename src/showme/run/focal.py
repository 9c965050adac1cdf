"""Whether SfM's free focal length replaces the default one of a video without intrinsics.

The default (:func:`showme.run.pipeline.default_intrinsics`: a 70-degree horizontal field of view) is a
guess with its own uncertainty, :data:`DEFAULT_FOCAL_REL_STD`. SfM with the focal length free gives
another estimate with the uncertainty of its bundle adjustment (``sfm``'s ``info.focal_std``,
:mod:`showme.poses.ba_covariance`). SfM's value is taken only when it is measurably better constrained
than the default and agrees with it and with itself; otherwise the default stays.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the default focal length's uncertainty (one standard deviation, relative): main cameras of phones and
#: webcams have horizontal fields of view of about 60-80 degrees, 0.83-1.21 times the 70-degree default
DEFAULT_FOCAL_REL_STD = 0.10
#: SfM's focal length is "better constrained" when its standard deviation is under this share of the default's
BETTER_BY = 0.5
#: how many combined standard deviations SfM's value may lie from the default (2.5: 25% when SfM's own
#: uncertainty is small, the field-of-view range above) and its fx from its fy
AGREEMENT_SIGMAS = 2.5


@dataclass(frozen=True)
class FocalChoice:
    """The focal lengths kept (pixels), whether they are SfM's, and why, in words."""

    fx: float
    fy: float
    from_sfm: bool
    verdict: str


def choose_focal(default_f: float, fx: float, fy: float, std: tuple[float, float] | None) -> FocalChoice:
    """SfM's ``fx``, ``fy`` (pixels) with their standard deviations ``std`` (pixels, or None when the
    bundle adjustment gave none) against the default focal length ``default_f`` (pixels)."""
    keep = lambda why: FocalChoice(default_f, default_f, False, why)  # noqa: E731
    if std is None:
        return keep(f"SfM's focal lengths {fx:.1f} / {fy:.1f} px were not used: its bundle adjustment gave no "
                    "uncertainty for them")
    sx, sy = float(std[0]), float(std[1])
    s_def = DEFAULT_FOCAL_REL_STD * default_f
    f = 0.5 * (fx + fy)
    s = max(sx, sy)  # of their mean: the two errors move together (one scene depth)
    said = f"SfM's focal length {f:.1f} px +- {100 * s / f:.1f}% (1 sd, from its bundle adjustment)"
    if not s < BETTER_BY * s_def:
        return keep(f"{said} is not better constrained than the default's +- {100 * DEFAULT_FOCAL_REL_STD:.0f}%")
    if abs(fx - fy) > AGREEMENT_SIGMAS * (sx**2 + sy**2) ** 0.5:
        return keep(f"{said} was not used: its fx {fx:.1f} and fy {fy:.1f} px disagree by more than their "
                    "uncertainty")
    if abs(f - default_f) > AGREEMENT_SIGMAS * (s**2 + s_def**2) ** 0.5:
        return keep(f"{said} was not used: it is {100 * (f / default_f - 1):+.0f}% from the default, more than "
                    "the two uncertainties allow")
    return FocalChoice(fx, fy, True, f"{said}, better constrained than the default's "
                                     f"+- {100 * DEFAULT_FOCAL_REL_STD:.0f}%")
