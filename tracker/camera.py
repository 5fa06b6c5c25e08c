"""A fixed overhead camera over the arena (paper Sec. 6.1): what it reports of the truth.

The image of ``width_px x height_px`` square pixels (default 470 x 570) is centred over
the region's bounding box grown by ``margin_m``, at the scale that fits it. A frame is
exposed every ``1 / frame_rate_hz`` seconds (default 30 frames/s). Effects, each of which
can be switched off:

- pixel noise: the true position plus Gaussian noise of ``pixel_noise_std_px`` pixels;
- quantisation: the measured position is the centre of the pixel containing it;
- heading noise: Gaussian, ``heading_noise_std_rad``;
- missed detections: each robot is missed with probability ``miss_probability`` per
  frame; robots outside the image are never detected;
- latency: frames reach subscribers ``latency_s`` after exposure (applied by the
  tracker node; frames stay stamped with their exposure time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from anicov.fields import LITERAL as f

PAPER_WIDTH_PX = 470
PAPER_HEIGHT_PX = 570
PAPER_FRAME_RATE_HZ = 30.0


@dataclass(frozen=True)
class Camera:
    """Camera geometry and imperfections.

    Parameters
    ----------
    origin_xy_m : tuple of float, (x0, y0)
        World position of the image corner of pixel (0, 0), metres; pixel columns grow
        with x and rows with y.
    metres_per_px : float
        Side of a (square) pixel on the ground, metres, > 0.
    width_px, height_px : int
        Image size in pixels, >= 1.
    frame_rate_hz : float
        Exposures per second of simulation time, > 0.
    quantise : bool
        Report pixel centres instead of exact positions.
    pixel_noise_std_px : float
        Standard deviation of the position noise, pixels, >= 0 (0 disables it).
    heading_noise_std_rad : float
        Standard deviation of the heading noise, radians, >= 0.
    latency_s : float
        Delay from exposure to publication, seconds, >= 0.
    miss_probability : float
        Probability of missing a robot in a frame, in [0, 1].
    """

    origin_xy_m: tuple[float, float]
    metres_per_px: float
    width_px: int = PAPER_WIDTH_PX
    height_px: int = PAPER_HEIGHT_PX
    frame_rate_hz: float = PAPER_FRAME_RATE_HZ
    quantise: bool = True
    pixel_noise_std_px: float = 0.0
    heading_noise_std_rad: float = 0.0
    latency_s: float = 0.0
    miss_probability: float = 0.0

    def __post_init__(self) -> None:
        origin = f.float_array(self.origin_xy_m, "camera.origin_xy_m", length=2)
        checked = {
            "origin_xy_m": (float(origin[0]), float(origin[1])),
            "metres_per_px": f.number(self.metres_per_px, "camera.metres_per_px", positive=True),
            "width_px": f.integer(self.width_px, "camera.width_px", minimum=1),
            "height_px": f.integer(self.height_px, "camera.height_px", minimum=1),
            "frame_rate_hz": f.number(self.frame_rate_hz, "camera.frame_rate_hz", positive=True),
            "quantise": f.boolean(self.quantise, "camera.quantise"),
            "latency_s": f.number(self.latency_s, "camera.latency_s", minimum=0.0),
            "miss_probability": f.number(
                self.miss_probability, "camera.miss_probability", minimum=0.0, maximum=1.0
            ),
        }
        for name in ("pixel_noise_std_px", "heading_noise_std_rad"):
            checked[name] = f.number(getattr(self, name), f"camera.{name}", minimum=0.0)
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def covering(
        cls,
        bounds: tuple[float, float, float, float],
        margin_m: float = 0.0,
        width_px: int = PAPER_WIDTH_PX,
        height_px: int = PAPER_HEIGHT_PX,
        **effects,
    ) -> Camera:
        """The camera whose image just covers ``bounds`` (xmin, ymin, xmax, ymax) + margin.

        ``effects`` are the remaining :class:`Camera` parameters.
        """
        margin_m = f.number(margin_m, "camera.margin_m", minimum=0.0)
        width_px = f.integer(width_px, "camera.width_px", minimum=1)
        height_px = f.integer(height_px, "camera.height_px", minimum=1)
        xmin, ymin, xmax, ymax = (float(v) for v in bounds)
        width_m, height_m = xmax - xmin + 2 * margin_m, ymax - ymin + 2 * margin_m
        scale = max(width_m / width_px, height_m / height_px)
        centre = np.array([xmin + xmax, ymin + ymax]) / 2
        origin = centre - scale * np.array([width_px, height_px]) / 2
        return cls((float(origin[0]), float(origin[1])), scale, width_px, height_px, **effects)

    def to_pixels(self, xy_m: np.ndarray) -> np.ndarray:
        """World positions (n, 2) in metres to continuous pixel coordinates (n, 2)."""
        return (np.asarray(xy_m, dtype=float) - self.origin_xy_m) / self.metres_per_px

    def to_metres(self, xy_px: np.ndarray) -> np.ndarray:
        """Continuous pixel coordinates (n, 2) to world positions (n, 2) in metres."""
        return np.asarray(xy_px, dtype=float) * self.metres_per_px + self.origin_xy_m


def observe(
    truth_xy_m: np.ndarray,
    truth_theta_rad: np.ndarray,
    camera: Camera,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What one exposure reports of the robots.

    Parameters
    ----------
    truth_xy_m : array_like, shape (n, 2)
        True positions, metres.
    truth_theta_rad : array_like, shape (n,)
        True headings, radians.
    camera : Camera
    rng : numpy.random.Generator
        Source of the noise and the misses (seeded by the caller).

    Returns
    -------
    detected : ndarray of bool, shape (n,)
    xy_m : ndarray, shape (n, 2)
        Measured positions, metres (NaN where not detected).
    theta_rad : ndarray, shape (n,)
        Measured headings in (-pi, pi], radians (NaN where not detected).
    """
    truth_xy_m = np.asarray(truth_xy_m, dtype=float).reshape(-1, 2)
    theta = np.asarray(truth_theta_rad, dtype=float).reshape(-1)
    n = len(truth_xy_m)
    pixels = camera.to_pixels(truth_xy_m)
    if camera.pixel_noise_std_px > 0:
        pixels = pixels + rng.normal(0.0, camera.pixel_noise_std_px, size=(n, 2))
    if camera.quantise:
        pixels = np.floor(pixels) + 0.5
    size = np.array([camera.width_px, camera.height_px])
    detected = np.all((pixels >= 0) & (pixels < size), axis=1)
    if camera.miss_probability > 0:
        detected &= rng.random(n) >= camera.miss_probability
    if camera.heading_noise_std_rad > 0:
        theta = theta + rng.normal(0.0, camera.heading_noise_std_rad, size=n)
    theta = np.pi - np.mod(np.pi - theta, 2 * np.pi)
    xy_m = np.where(detected[:, None], camera.to_metres(pixels), np.nan)
    return detected, xy_m, np.where(detected, theta, np.nan)
