"""The boundary cue of a mono camera: intensity and texture where there is no colour.

Many rover cameras are monochrome. Their frames come as one channel (``cv2.IMREAD_GRAYSCALE``,
a 2-D array) or as three equal channels, and the colour model of :mod:`wheelsink.wtb` then has
one dimension left: a painted face as bright as the soil is soil to it. What still tells them
apart is texture: the soil is grain, pebbles and clods, the face smooth paint. This module gives
the WTB stage, per pixel, three features in place of B, G and R:

- ``I``, the intensity (grey levels);
- ``T_E`` and ``T_S``, Laws' texture energies (Laws 1980) of the horizontal edge mask E5 and
  spot mask S5, each smoothed vertically by the level mask L5, on a log scale in
  grey-level-like units.

The 5-tap masks (Laws 1980, ch. 4) are ``L5 = (1, 4, 6, 4, 1) / 16``, ``E5 = (-1, -2, 0, 2, 1)``
and ``S5 = (-1, 0, 2, 0, -1)``. The 2-D masks are outer products, vertical x horizontal,
``M_E = L5' E5`` and ``M_S = L5' S5``, so they answer to texture that varies along the image
rows and not to a horizontal step: the soil edge runs near horizontally across the wheel face,
and a mask that saw it as texture would spread the step's own energy over the soil next to it.
The texture energy measure (TEM, Laws 1980 eq. 4.2) is the mean absolute response over a
``w x w`` window (w = :data:`TEXTURE_WINDOW_PX`),

    TEM_k(i, j) = (1 / w^2) sum_{|m|, |n| <= (w - 1) / 2} |(M_k * I)(i + m, j + n)|,

and the features are

    T_k = TEXTURE_SCALE ln(TEM_k + NOISE_FLOOR) + TEXTURE_OFFSET,

``NOISE_FLOOR`` keeping a noiseless face finite. A gain g on the frame moves I by I ln g and
each T_k by TEXTURE_SCALE ln g: the soil Gaussian is widened along that direction for the
light's variation across the frame. (Dividing TEM by the window's mean brightness would make
T_k independent of the light, but next to a bright face that mean is the face's, and the soil
there read as smooth.) Haralick, Shanmugam and Dinstein (1973) measure texture from grey-level
co-occurrence statistics instead; the energies here need only two separable filters and two
box filters per region, which is what keeps a tracked frame within its budget.

The soil / wheel model in this feature space is a :class:`MonoModel`: the same Gaussian soil
and k-means wheel modes as :func:`wheelsink.wtb.colour_model` (so :func:`wheelsink.wtb.soil_log_ratio`
and :func:`wheelsink.wtb.column_boundaries` run on it), with three differences the features
need: texture beyond the soil's own counts as the soil's (the face is smooth; more texture
than the soil's is an edge, :meth:`MonoModel.capped`), the ring test above the soil and the
sub-pixel edge read the intensity (:meth:`MonoModel.edge_positions`; the texture energies
are window means, blurred over +-6 px), and where the intensity steps by less than
:data:`MIN_INTENSITY_STEP` the edge is the 0.5 crossing of the linear texture energies.

What it gives (``wtb-wcp`` cold, grey copies (cv2.cvtColor, one channel) of the benchmark's
accuracy frames ``synth.make_dataset(n, seed, camera="mixed", out_of_contact_prob=0.08,
out_of_view_prob=0.05)``, :func:`wheelsink.bench.grey_table`; seed 7 is the benchmark's and the
test suite's set, whose first 40 frames this cue was developed on and on which the face-edge
exclusion below was set; seeds 11 and 23 were not looked at before; "wrong": an ok row off by
more than max(3 sigma, 0.3 mm) in z or max(3 sigma, 1 deg) in theta1)::

    set                    cue      measured  mean |dz|  z >= 8 mm in 1 %  wrong  RMS dz/sigma
    seed 7, 173 in contact colour*   85 %     0.167 mm   121/137           5      2.50
                           mono***   94 %     0.069 mm   130/137           3      0.91 (0.77 **)
                           mono      92 %     0.042 mm   132/137           0      0.77
    seed 11, 84            mono***   93 %     0.104 mm    66/69            2      2.28 (0.64 **)
                           mono      93 %     0.045 mm    66/69            1      0.67
    seed 23, 84            mono***   90 %     0.106 mm    63/67            2      1.71 (0.71 **)
                           mono      89 %     0.039 mm    63/67            0      0.74
    face and sticker at    colour*    0 %        -          0/32           0        -
    the soil's luma, 40    mono***   58 %     0.141 mm    13/32            1      1.32
    (the same frames in colour: 97 %, 0.030 mm, 137/137, 0 wrong, RMS 0.74 on seed 7)

``*`` the colour model on the grey frame (``boundary_cue: colour``, the detector before this
cue); ``**`` without the one row per set beyond 5 sigma; ``***`` boundary points on the face's
edges kept (before the exclusion). Those gross errors were shallow frames (z 2-8 mm) where the
soil meets the face band between the sticker's dark outline and the rim band, or the rim band
alone: that band has no wheel mode of its own and its grey level lies within the soil's spread,
so it reads as soil, and the column scan ran on to the next step of the face. Its boundary
points lay on a circle concentric with the wheel, the outline's or the rim band's edge (to a
tenth of a pixel), 0.8-4.3 mm too deep. The detector now reads the face's concentric steps on
the upper face and leaves the boundary points on them out of a mono frame's line fit
(:meth:`wheelsink.detector.Detector._face_edge_radii`); the one wrong row left is off in theta1
only, at z 2.7 mm.

The detector asks :class:`BoundaryCue` for its WTB samples (``sample``) and models (``model``);
on a colour frame both are :meth:`ViewMapping.sample <wheelsink.calibration.ViewMapping.sample>`
and :func:`wheelsink.wtb.colour_model` themselves. Features are computed only where samples are
asked for: a dense tile over a block of columns, per-pixel patches for scattered samples.

References
----------
K. I. Laws, *Textured Image Segmentation*, PhD thesis, University of Southern California,
USCIPI report 940 (1980), ch. 4 (masks, eq. 4.2 texture energy); K. I. Laws, "Rapid texture
identification", Proc. SPIE 238, 376-381 (1980).
R. M. Haralick, K. Shanmugam, I. Dinstein, "Textural features for image classification",
IEEE Trans. SMC 3(6), 610-621 (1973).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._stats import median, quantile
from .wtb import ColourModel, colour_model

__all__ = ["CUES", "is_mono", "as_bgr", "texture_features", "MonoModel", "mono_model", "BoundaryCue",
           "TEXTURE_WINDOW_PX", "TEXTURE_SCALE", "TEXTURE_OFFSET", "NOISE_FLOOR"]

#: The values of ``detection.boundary_cue``
CUES = ("auto", "colour", "mono")
#: Laws' 5-tap masks (Laws 1980, ch. 4)
L5 = np.array([1, 4, 6, 4, 1], np.float32) / 16
E5 = np.array([-1, -2, 0, 2, 1], np.float32)
S5 = np.array([-1, 0, 2, 0, -1], np.float32)
#: TEM window w (camera px): 9 averages enough grain for soil and face to separate under
#: sensor noise (5 and 7 left runs of soil pixels reading as face, and the column scan missed
#: them: 28 and 34 of 36 grey frames measured against 35); 13 blurs the textural edge too far
TEXTURE_WINDOW_PX = 9
#: Log-scale of the texture features: a factor e in texture energy is 24 units; a noiseless
#: face (TEM 0) reads 11, a sharp step of 200 grey levels 194: inside 0-255
TEXTURE_SCALE = 24.0
TEXTURE_OFFSET = 40.0
NOISE_FLOOR = 0.3  #: grey levels added to TEM: quantisation noise of an 8-bit camera
#: margin of a feature tile, px: the mask's half-width, the window's and one for bilinear reads
_MARGIN = 2 + TEXTURE_WINDOW_PX // 2 + 2


def is_mono(frame: np.ndarray, tol: int = 2, min_share: float = 0.99) -> bool:
    """Whether a frame has no colour: 2-D, or three channels equal to within ``tol`` grey levels
    (JPEG's chroma rounding) on at least ``min_share`` of a sparse grid of pixels."""
    f = np.asarray(frame)
    if f.ndim == 2:
        return True
    g = f[::7, ::7].astype(np.int16)
    d = np.maximum(np.abs(g[..., 0] - g[..., 1]), np.abs(g[..., 1] - g[..., 2]))
    return bool(np.mean(d <= tol) >= min_share)


def as_bgr(frame):
    """A 2-D uint8 frame (one channel) as the three-channel BGR frame the detector reads;
    anything else unchanged (``check_frame`` then says what is wrong with it)."""
    if isinstance(frame, np.ndarray) and frame.ndim == 2 and frame.dtype == np.uint8:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    return frame


def _energy(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TEM of M_E and M_S (eq. 4.2) of the float32 grey image ``img`` (same shape)."""
    w = (TEXTURE_WINDOW_PX, TEXTURE_WINDOW_PX)
    e = cv2.sepFilter2D(img, cv2.CV_32F, E5, L5, borderType=cv2.BORDER_REFLECT_101)
    s = cv2.sepFilter2D(img, cv2.CV_32F, S5, L5, borderType=cv2.BORDER_REFLECT_101)
    e = cv2.boxFilter(np.abs(e), -1, w, borderType=cv2.BORDER_REFLECT_101)
    s = cv2.boxFilter(np.abs(s), -1, w, borderType=cv2.BORDER_REFLECT_101)
    return e, s


def _log_features(inten, e, s) -> np.ndarray:
    """(..., 3) features (I, T_E, T_S) from intensity and TEMs (module equations)."""
    te = TEXTURE_SCALE * np.log(e + NOISE_FLOOR) + TEXTURE_OFFSET
    ts = TEXTURE_SCALE * np.log(s + NOISE_FLOOR) + TEXTURE_OFFSET
    # inside 1-250: a texture value never reads as a clipped (255) or crushed (0) pixel
    return np.stack([inten, np.clip(te, 1.0, 250.0), np.clip(ts, 1.0, 250.0)], axis=-1).astype(np.float32)


def _linear_energy(T):
    """TEM back from the log feature T (the inverse of the module equation)."""
    return np.exp((T - TEXTURE_OFFSET) / TEXTURE_SCALE) - NOISE_FLOOR


def texture_features(gray: np.ndarray) -> np.ndarray:
    """Features (I, T_E, T_S) of every pixel of a grey image (module docstring).

    Parameters
    ----------
    gray : ndarray (H, W), uint8 or float, grey levels.

    Returns
    -------
    ndarray (H, W, 3), float32.
    """
    img = np.ascontiguousarray(gray, dtype=np.float32)
    return _log_features(img, *_energy(img))


@dataclass(frozen=True)
class MonoModel(ColourModel):
    """:class:`wheelsink.wtb.ColourModel` over the features (I, T_E, T_S) instead of BGR."""

    #: the features whose step across the boundary is sharp: the intensity (the energies are
    #: window means); :func:`wheelsink.wtb.column_boundaries` tells a ring above the soil from a
    #: blurred edge on them
    edge_channels = [0]

    def soil_gaussian(self, samples: np.ndarray):
        """Mean, whitener and log-determinant of the soil in ``samples`` (N, 3), trimmed by
        this model's soil Gaussian (beyond 5 sigma: pebbles, stray face pixels): the tracked
        model's soil part re-estimated (``wheelsink.wtb._soil_gaussian`` with a prior)."""
        z = (samples - self.soil_mean) @ self.soil_whitener.T
        core = samples[(z * z).sum(axis=1) < 25.0]
        return _feature_gaussian(core if len(core) >= 10 else samples)

    def capped(self, features: np.ndarray) -> np.ndarray:
        """Features (..., 3) with each texture energy above the soil's mean set to it.

        The face is smooth and the soil textured, so texture beyond the soil's own is no sign
        of the wheel: it is the energy of an edge (a strong step tilted from the image rows,
        a spoke's side, a pebble's outline), and would make the soil just below a bright face
        look like neither. There the intensity decides.
        """
        out = np.array(features, dtype=np.float32, copy=True)
        np.minimum(out[..., 1:], self.soil_mean[1:].astype(np.float32), out=out[..., 1:])
        return out

    def edge_positions(self, colours, ys, rows, cols, cs, cw):
        """Sub-pixel boundary position in the columns ``cols`` whose classified edge is at row
        ``rows`` (:func:`wheelsink.wtb.column_boundaries` on this model).

        Where the intensity steps by at least :data:`MIN_INTENSITY_STEP` across it: the peak of
        the intensity gradient down the column (differences over 3 rows, so soil grain does not
        make peaks of its own), in rows ``rows - 9`` to ``rows + 5``, refined by a parabola
        through the peak and its neighbours. The edge of a symmetrically blurred step is its
        gradient's peak; a mono camera's grey levels lie on wheel and soil pixels alike and its
        texture energies are window means, so the classified edge can land a few rows off it
        either way, and the colour path's 0.5 level between the classified sides follows it.
        Else the 0.5 crossing
        of the linear texture energies (a window mean over a step in energy is a linear ramp
        centred on it; the log features would put it towards the smooth side), nearest the
        classified edge.

        Parameters
        ----------
        colours : ndarray (n_rows, n_cols, 3), features down the columns.
        ys : ndarray (n_rows, n_cols), their y (view px).
        rows, cols : ndarray (n,), classified edge row and column index.
        cs, cw : ndarray (n, 3), soil-side and wheel-side features.

        Returns
        -------
        y (n,) view px, and whether each column has a position.
        """
        n_rows = colours.shape[0]
        r = np.arange(len(cols))
        # texture: 0.5 crossing of the linear energies, rows - 4 to rows + 3
        rw = np.clip(rows[:, None] + np.arange(-4, 4), 0, n_rows - 1)
        yw = ys[rw, cols[:, None]]
        ls, lw, lp = (_linear_energy(v) for v in (cs[:, 1:], cw[:, 1:], colours[rw, cols[:, None], 1:]))
        u = lw - ls
        t = ((lp - ls[:, None]) * u[:, None]).sum(axis=2) / np.maximum((u * u).sum(axis=1), 1e-9)[:, None]
        cross = (t[:, :-1] >= 0.5) & (t[:, 1:] < 0.5)
        k = np.argmin(np.where(cross, np.abs(np.arange(7) + 0.5 - 4.0), np.inf), axis=1)
        t0, t1 = t[r, k], t[r, k + 1]
        frac = np.clip((t0 - 0.5) / np.where(t0 != t1, t0 - t1, 1.0), 0, 1)
        y_t = yw[r, k] + frac * (yw[r, k + 1] - yw[r, k])
        has_t = cross.any(axis=1)
        # intensity: the strongest peak of the 3-px gradient, rows - 9 to rows + 5
        dI = cw[:, 0] - cs[:, 0]
        rg = np.clip(rows[:, None] + np.arange(-9, 6), 0, n_rows - 1)
        inten = colours[rg, cols[:, None], 0]
        yg = ys[rg, cols[:, None]]
        g1 = -np.sign(dI)[:, None] * np.diff(inten, axis=1)  # > 0 across the wheel-to-soil step, downwards
        g3 = g1[:, :-2] + g1[:, 1:-1] + g1[:, 2:]  # centred on the row gaps 1 .. n - 2
        g3 = np.where(np.isfinite(g3), g3, -np.inf)
        j = np.argmax(g3[:, 1:-1], axis=1) + 1  # an interior maximum, with both neighbours
        gm, g0, gp = g3[r, j - 1], g3[r, j], g3[r, j + 1]
        den = gm - 2 * g0 + gp
        ok_par = np.isfinite(gm) & np.isfinite(gp) & (den < 0)
        off = np.clip(np.where(ok_par, 0.5 * (gm - gp) / np.where(ok_par, den, -1.0), 0.0), -0.5, 0.5)
        k = j + 1  # the row gap of g3[:, j] lies between rows k and k + 1 of the window
        y_i = yg[r, k] + (0.5 + off) * (yg[r, k + 1] - yg[r, k])
        # the step across the peak, between the rows 2.5 px either side of it
        step = np.abs(inten[r, np.maximum(k - 2, 0)] - inten[r, np.minimum(k + 3, inten.shape[1] - 1)])
        has_i = np.isfinite(g0) & (g0 > 0) & np.isfinite(step)
        use_i = np.nan_to_num(step) >= MIN_INTENSITY_STEP
        return np.where(use_i, y_i, y_t), np.where(use_i, has_i, has_t)


#: Intensity step across the boundary (grey levels) from which the sub-pixel edge is placed
#: on the intensity profile (:meth:`MonoModel.edge_positions`)
MIN_INTENSITY_STEP = 20.0
#: Sensor noise floors (sd) of I and of each T, and the sd of ln(light) across the soil and
#: the face: a gain g moves I by I ln g and each T by TEXTURE_SCALE ln g. The colour model
#: takes 0.15-0.2, since chroma still tells soil from face under it; in one grey level so wide a
#: spread made a face band 20 levels off the soil soil (36 grey frames: mean |dz| 0.14 mm with
#: 0.15, 0.07 mm with 0.05)
FLOOR_I, FLOOR_T, LIGHT_REL_SD = 4.0, 4.0, 0.05


def _feature_gaussian(samples):
    """Mean, whitener and log-determinant of feature samples (N, 3), widened for noise and light."""
    mean = samples.mean(axis=0)
    dev = samples - mean
    cov = (dev.T @ dev) / (len(samples) - 1) if len(samples) > 3 else np.zeros((3, 3))
    light = LIGHT_REL_SD * np.array([mean[0], TEXTURE_SCALE, TEXTURE_SCALE])
    cov = cov + np.diag([FLOOR_I ** 2, FLOOR_T ** 2, FLOOR_T ** 2]) + np.outer(light, light)
    L = np.linalg.cholesky(cov)
    return mean, np.linalg.inv(L), float(2 * np.log(np.diag(L)).sum())


def mono_model(soil_samples: np.ndarray, wheel_samples: np.ndarray, *, n_modes=6, min_mode_d2=1.0):
    """The soil / wheel model in feature space (:class:`MonoModel`).

    Parameters
    ----------
    soil_samples : ndarray (N, 3), features of pixels known to be soil (N >= 10).
    wheel_samples : ndarray (M, 3), features of pixels on the upper wheel face.
    n_modes : int
        Wheel modes (k-means): sticker, face, rings and spokes, rim band, and their outlines.
        Six, as the colour model: a seventh gave the narrow face band between the sticker and
        the rim band a mode of its own on a shallow frame that read it as soil, but on a
        stream whose face is 24 grey levels off the soil it landed between the two and took
        the soil for the wheel (tracking lost, errors to 3 mm).
    min_mode_d2 : float
        Wheel modes closer than this (squared Mahalanobis distance) to the soil mean are
        dropped, as in :func:`wheelsink.wtb.colour_model`.

    Returns
    -------
    MonoModel, or None when either sample set is too small or no wheel mode differs from the soil.
    """
    soil_samples = soil_samples[np.all(np.isfinite(soil_samples), axis=1)]
    wheel_samples = wheel_samples[np.all(np.isfinite(wheel_samples), axis=1)]
    if len(soil_samples) < 10 or len(wheel_samples) < 4 * n_modes:
        return None
    # robust to pebbles: the 10 % farthest from the median (in robust sd units) are trimmed
    med = np.array([median(soil_samples[:, k]) for k in range(3)])
    mad = np.array([median(np.abs(soil_samples[:, k] - med[k])) for k in range(3)]) * 1.4826 + 1.0
    d = np.linalg.norm((soil_samples - med) / mad, axis=1)
    core = soil_samples[d <= quantile(d, 0.9)] if len(soil_samples) > 20 else soil_samples
    mean, W, logdet = _feature_gaussian(core)
    wheel_samples = wheel_samples.copy()
    np.minimum(wheel_samples[:, 1:], mean[1:], out=wheel_samples[:, 1:])  # as MonoModel.capped
    # k-means from intensity-quantile labels
    # (deterministic whatever the state of OpenCV's random generator)
    inten = wheel_samples[:, 0]
    init = np.minimum((np.argsort(np.argsort(inten)) * n_modes) // len(inten), n_modes - 1)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    _, labels, _ = cv2.kmeans(wheel_samples.astype(np.float32), n_modes,
                              init.astype(np.int32).reshape(-1, 1), crit, 1, cv2.KMEANS_USE_INITIAL_LABELS)
    labels = labels.ravel()
    means, whiteners, logdets = [], [], []
    for k in range(n_modes):
        pts = wheel_samples[labels == k]
        if len(pts) < 3:
            continue
        m, Wk, ld = _feature_gaussian(pts)
        zm = (m - mean) @ W.T
        # a wheel mode inside the soil's own spread cannot be told from soil
        if float(zm @ zm) >= min_mode_d2:
            means.append(m)
            whiteners.append(Wk)
            logdets.append(ld)
    if not means:
        return None
    return MonoModel(mean, W, logdet, np.array(means), np.array(whiteners), np.array(logdets))


class BoundaryCue:
    """The WTB stage's samples and model for one detector: colour, or intensity and texture.

    Parameters
    ----------
    setting : str
        ``detection.boundary_cue``: ``auto`` (mono features when the frame has no colour,
        :func:`is_mono`), ``colour`` (the colour model always, as before this cue existed) or
        ``mono`` (intensity and texture always; a colour frame is read as its grey).

    Call :meth:`begin` with each frame before measuring it.
    """

    def __init__(self, setting: str = "auto"):
        if setting not in CUES:
            raise ValueError(f"boundary_cue: expected one of {', '.join(CUES)}, got {setting!r}")
        self.setting = setting
        self.mono = False
        self._frame = None
        self._tiles: list[tuple[int, int, int, int, np.ndarray]] = []

    def begin(self, frame):
        """Start a frame: a 2-D frame as BGR (:func:`as_bgr`), the cue chosen, the feature tiles
        of the last frame dropped. Returns the frame the detector reads."""
        self._tiles = []
        self._frame = self._grey = None
        if (not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim not in (2, 3)
                or (frame.ndim == 3 and frame.shape[2] != 3) or min(frame.shape[:2]) < 1):
            self.mono = False
            return frame
        bgr = as_bgr(frame)
        equal = self.setting != "colour" and is_mono(frame)
        self.mono = equal or self.setting == "mono"
        if self.mono:
            self._frame = bgr
            # the intensity the features read: the frame itself when it has one channel, one
            # of three equal ones (no conversion), else the luma (eq. 11)
            self._grey = frame if frame.ndim == 2 else frame[..., 1] if equal else cv2.cvtColor(
                frame, cv2.COLOR_BGR2GRAY)
        return bgr

    def model(self, soil_samples, wheel_samples):
        """:func:`mono_model` on a mono frame, else :func:`wheelsink.wtb.colour_model`."""
        if self.mono:
            return mono_model(soil_samples, wheel_samples)
        return colour_model(soil_samples, wheel_samples)

    def sample(self, mapping, frame, x, y):
        """WTB samples at view points (x, y): BGR (``mapping.sample``) on a colour frame, the
        features (I, T_E, T_S) on a mono one; NaN outside the camera frame."""
        if not self.mono or frame is not self._frame:
            return mapping.sample(frame, x, y)
        x = np.asarray(x, dtype=np.float64)
        out = np.full(x.shape + (3,), np.nan, np.float32)
        if x.size == 0:
            return out
        u, v = mapping.view_to_camera(x.astype(np.float32), np.asarray(y, dtype=np.float32))
        hf, wf = frame.shape[:2]
        inside = (u >= 0) & (v >= 0) & (u <= wf - 1) & (v <= hf - 1)
        if not inside.any():
            return out
        ui, vi = u[inside], v[inside]
        box = (int(np.floor(ui.min())), int(np.floor(vi.min())), int(np.ceil(ui.max())) + 1,
               int(np.ceil(vi.max())) + 1)
        tile = self._tile_for(box)
        area = (box[2] - box[0] + 1) * (box[3] - box[1] + 1)
        if tile is None and ui.size < 0.02 * area:
            out[inside] = self._patch_features(ui, vi)
            return out
        if tile is None:
            tile = self._add_tile(box)
        x0, y0, _, _, energies = tile
        s = cv2.remap(energies, (ui - x0).reshape(1, -1), (vi - y0).reshape(1, -1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
        out[inside] = _log_features(s[:, 0], s[:, 1], s[:, 2])  # the logs of the samples only
        return out

    def _tile_for(self, box):
        for t in self._tiles:
            if t[0] <= box[0] and t[1] <= box[1] and box[2] <= t[2] and box[3] <= t[3]:
                return t
        return None

    def _add_tile(self, box):
        """Intensity and TEMs (linear) over the camera box (x0, y0, x1, y1) (inclusive), computed
        from the frame with a margin for the masks and windows, and kept for the rest of the
        frame; :meth:`sample` reads them bilinearly and takes the logs of what it read."""
        hf, wf = self._frame.shape[:2]
        x0, y0 = max(box[0] - _MARGIN, 0), max(box[1] - _MARGIN, 0)
        x1, y1 = min(box[2] + _MARGIN + 1, wf), min(box[3] + _MARGIN + 1, hf)
        img = np.ascontiguousarray(self._grey[y0:y1, x0:x1], dtype=np.float32)
        tile = (x0, y0, x1 - 1, y1 - 1, cv2.merge([img, *_energy(img)]))
        self._tiles.append(tile)
        return tile

    def _patch_features(self, u, v) -> np.ndarray:
        """Features (N, 3) at the nearest pixels of scattered camera points (u, v), each from
        its own patch (the tile's equations on the patch, no tile kept)."""
        hf, wf = self._frame.shape[:2]
        h = TEXTURE_WINDOW_PX // 2 + 2  # the window's half-width plus the mask's
        ui = np.clip(np.rint(u).astype(np.int64), h, wf - 1 - h)
        vi = np.clip(np.rint(v).astype(np.int64), h, hf - 1 - h)
        off = np.arange(-h, h + 1)
        rows = vi[:, None, None] + off[None, :, None]
        cols = ui[:, None, None] + off[None, None, :]
        P = self._grey[rows, cols].astype(np.float32)
        # (N, 2h+1, 2h+1): the masks' valid part, then the window mean of its absolute value
        def conv(P, kx, ky):
            a = sum(kx[j] * P[:, :, j:j + P.shape[2] - 4] for j in range(5))
            return sum(ky[i] * a[:, i:i + a.shape[1] - 4] for i in range(5))
        e = np.abs(conv(P, E5, L5)).mean(axis=(1, 2))
        s = np.abs(conv(P, S5, L5)).mean(axis=(1, 2))
        return _log_features(P[:, h, h], e, s)
