"""Loading and validating the measurement config (YAML).

Every error is one line that names the file, the key and what was expected, raised as
:class:`ConfigError`. Unknown keys are errors, not silently ignored.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from configs import config_path
from configs.schema import Section

__all__ = [
    "ConfigError",
    "WheelConfig",
    "HomographyConfig",
    "IntrinsicsConfig",
    "DetectionConfig",
    "Config",
    "load_config",
    "config_from_dict",
    "default_config_path",
]


class ConfigError(ValueError):
    """A config file or dict is not valid; the message names the file and the key."""


class _Section(Section):
    """A mapping of the measurement config (:class:`configs.schema.Section`), plus numeric arrays.

    Its :meth:`fail` takes the full dotted key (``sec.fail(sec.path("matrix"), ...)``), as the
    readers of this module and of :mod:`wheelsink.board` call it; ``raw`` takes ``required``."""

    error = ConfigError
    hint = "check the spelling; see configs/default.yaml"
    none_is_empty = True

    def fail(self, key: str, what: str):
        self._raise(key, what)

    def raw(self, key, default=..., required=False):
        return super().raw(key, ... if required else default)

    def array(self, key, shape, default=..., *, positive=False):
        """A numeric array; ``shape`` may hold None for a free dimension."""
        value = self.raw(key, default)
        if value is None and default is None:
            return None
        want = "x".join("N" if s is None else str(s) for s in shape)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            self.fail(self.path(key), f"expected a numeric array of shape {want}, got {value!r}")
        if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
            self.fail(self.path(key), f"expected a numeric array of shape {want}, got shape "
                      f"{'x'.join(map(str, arr.shape)) or 'scalar'}")
        if not np.all(np.isfinite(arr)):
            self.fail(self.path(key), "expected finite numbers")
        if positive and np.any(arr <= 0):
            self.fail(self.path(key), f"expected positive numbers, got {value!r}")
        return arr

    def section(self, key, required=False) -> _Section:
        return super().section(key, ... if required else None)


@dataclass(frozen=True)
class WheelConfig:
    radius_m: float
    #: direction of travel in the wheel-plane view: the entry angle is measured on this side
    travel_direction: str = "right"


@dataclass(frozen=True)
class HomographyConfig:
    """Camera pixels -> wheel-plane view pixels."""

    matrix: np.ndarray  #: 3x3, maps camera (u, v, 1) to view (x, y, w)
    view_size_px: tuple[int, int]  #: (width, height) of the wheel-plane view
    view_px_per_m: float | None = None  #: scale of the view, when the calibration knows it


@dataclass(frozen=True)
class IntrinsicsConfig:
    camera_matrix: np.ndarray  #: 3x3 K
    dist_coeffs: np.ndarray  #: OpenCV distortion coefficients (k1, k2, p1, p2[, k3...])


@dataclass(frozen=True)
class DetectionConfig:
    radius_px: tuple[float, float]  #: search window for the wheel radius in the view
    n_rays: int = 192  #: radial rays sampled for the rim edge
    hough_scale: float = 0.25  #: image scale at which the coarse Hough search runs
    column_step_px: int = 3  #: spacing of the boundary columns in the fine pass
    boundary_roi_px: tuple[float, float, float, float] | None = None  #: x0, y0, x1, y1 (view)
    min_rim_support: float = 0.4  #: fraction of visible rim rays that must agree with the circle
    max_rim_residual_px: float = 1.0  #: RMS residual above which a rim fit is rejected
    min_boundary_points: int = 12
    max_sinkage_frac: float = 0.75  #: deepest sinkage searched in a cold search, fraction of R
    tracking: bool = True
    parallel: bool = True  #: run WTB and WCP concurrently (OpenCV and numpy release the GIL)
    #: the camera draws edges as whole pixels (no anti-aliasing, e.g. PyBullet's TinyRenderer):
    #: the 1-sigma then follows the chord's pixel staircase (wheelsink.uncertainty, raster model)
    hard_edged_raster: bool = False
    #: the camera is fixed to the limb, so the wheel stays put in the view: a cold-search circle
    #: far from the last measured frame's is refused (``implausible``) until it persists
    camera_on_limb: bool = False
    #: the wheel / soil boundary cue: ``colour`` (the colour model), ``mono`` (intensity and
    #: texture, wheelsink.mono) or ``auto`` (mono when the frame has no colour: one channel, or
    #: three equal ones)
    boundary_cue: str = "auto"


@dataclass(frozen=True)
class Config:
    wheel: WheelConfig
    homography: HomographyConfig
    detection: DetectionConfig
    intrinsics: IntrinsicsConfig | None = None
    source: str = "<dict>"
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def view_size_px(self) -> tuple[int, int]:
        return self.homography.view_size_px


def default_config_path() -> Path:
    """The embedded default config (the seed paper's setup)."""
    return config_path("default.yaml")


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a measurement config.

    Parameters
    ----------
    path : str or Path, optional
        YAML file. ``None`` loads the embedded default (the seed paper's setup).

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        One line naming the file, the key and what was expected.
    """
    path = Path(path) if path is not None else default_config_path()
    return config_from_dict(read_yaml_file(path), source=str(path))


def read_yaml_file(path: str | Path):
    """The parsed content of a YAML config file.

    Raises
    ------
    ConfigError
        One line naming the file: not found, unreadable, not UTF-8 (the byte and its offset), or
        not YAML (the line).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})") \
            from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror or exc})") from None


def _homography(sec: _Section) -> HomographyConfig:
    size = sec.array("view_size_px", (2,), positive=True)
    if np.any(size != np.round(size)) or np.any(size > 20000):
        sec.fail(sec.path("view_size_px"), f"expected two whole numbers below 20000, got {size.tolist()}")
    view_size = (int(size[0]), int(size[1]))
    if sec.has("matrix"):
        if sec.has("src_px") or sec.has("dst_px"):
            sec.fail(sec.path("matrix"), "give either matrix or src_px/dst_px, not both")
        H = sec.array("matrix", (3, 3))
    else:
        src = sec.array("src_px", (None, 2))
        dst = sec.array("dst_px", (None, 2))
        if len(src) < 4:
            sec.fail(sec.path("src_px"), f"expected at least 4 points, got {len(src)}")
        if len(dst) != len(src):
            sec.fail(sec.path("dst_px"), f"expected {len(src)} points (as many as src_px), got {len(dst)}")
        from .calibration import homography_from_points

        try:
            H = homography_from_points(src, dst)
        except ValueError as exc:
            sec.fail(sec.path("src_px"), str(exc))
    if abs(np.linalg.det(H)) < 1e-12 or not np.isfinite(np.linalg.cond(H)) or np.linalg.cond(H) > 1e12:
        sec.fail(sec.path("matrix" if sec.has("matrix") else "src_px"), "homography is singular")
    scale = sec.number("view_px_per_m", None, positive=True)
    sec.finish()
    # H[2, 2] = 1 where possible (the usual form); a homography may have H[2, 2] = 0
    H = H / H[2, 2] if abs(H[2, 2]) > 1e-12 * np.abs(H).max() else H / np.linalg.norm(H)
    return HomographyConfig(matrix=H, view_size_px=view_size, view_px_per_m=scale)


def config_from_dict(data: Any, source: str = "<dict>") -> Config:
    """Validate a config given as a dict (as parsed from YAML). See :func:`load_config`."""
    top = _Section(data, source, "")
    w = top.section("wheel", required=True)
    wheel = WheelConfig(
        radius_m=w.number("radius_m", positive=True, high=10.0),
        travel_direction=w.choice("travel_direction", ("right", "left"), "right"),
    )
    w.finish()

    cam = top.section("camera", required=True)
    homography = _homography(cam.section("homography", required=True))
    intrinsics = None
    if cam.has("intrinsics"):
        i = cam.section("intrinsics")
        K = i.array("camera_matrix", (3, 3))
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            i.fail(i.path("camera_matrix"), "expected positive focal lengths fx, fy")
        dist = i.array("dist_coeffs", (None,))
        if len(dist) not in (4, 5, 8):
            i.fail(i.path("dist_coeffs"), f"expected 4, 5 or 8 coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]), "
                   f"got {len(dist)}")
        i.finish()
        intrinsics = IntrinsicsConfig(camera_matrix=K, dist_coeffs=dist)
    cam.finish()

    d = top.section("detection")
    vw, vh = homography.view_size_px
    if d.has("radius_px"):
        rad = d.array("radius_px", (2,), positive=True)
    elif homography.view_px_per_m:
        r = wheel.radius_m * homography.view_px_per_m
        rad = np.array([0.97 * r, 1.03 * r])
    else:
        d.fail(d.path("radius_px"), "missing: give the radius window in view pixels, or "
               "camera.homography.view_px_per_m to derive it")
    if rad[0] >= rad[1]:
        d.fail(d.path("radius_px"), f"expected [min, max] with min < max, got {rad.tolist()}")
    if 2 * rad[0] > min(vw, vh):
        d.fail(d.path("radius_px"), f"window {rad.tolist()} is larger than the {vw}x{vh} view")
    roi = d.array("boundary_roi_px", (4,), None)
    if roi is not None:
        if not (0 <= roi[0] < roi[2] <= vw and 0 <= roi[1] < roi[3] <= vh):
            d.fail(d.path("boundary_roi_px"), f"expected x0 < x1 <= {vw} and y0 < y1 <= {vh} "
                   f"inside the view, got {roi.tolist()}")
        roi = tuple(float(v) for v in roi)
    detection = DetectionConfig(
        radius_px=(float(rad[0]), float(rad[1])),
        n_rays=d.number("n_rays", 192, integer=True, low=32, high=4096),
        hough_scale=d.number("hough_scale", 0.25, low=0.1, high=1.0),
        column_step_px=d.number("column_step_px", 3, integer=True, low=1, high=16),
        boundary_roi_px=roi,
        min_rim_support=d.number("min_rim_support", 0.4, low=0.05, high=1.0),
        max_rim_residual_px=d.number("max_rim_residual_px", 1.0, positive=True),
        min_boundary_points=d.number("min_boundary_points", 12, integer=True, low=3),
        max_sinkage_frac=d.number("max_sinkage_frac", 0.75, low=0.05, high=1.0),
        tracking=d.boolean("tracking", True),
        parallel=d.boolean("parallel", True),
        hard_edged_raster=d.boolean("hard_edged_raster", False),
        camera_on_limb=d.boolean("camera_on_limb", False),
        boundary_cue=d.choice("boundary_cue", ("auto", "colour", "mono"), "auto"),
    )
    d.finish()
    top.finish()
    return Config(wheel=wheel, homography=homography, detection=detection, intrinsics=intrinsics,
                  source=source, raw=data)
