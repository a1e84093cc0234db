"""Frame sources (images, folders, videos, cameras, ROS bags) and the per-frame CSV writer.

A source never raises on one bad frame: an unreadable image, or a video that ends early,
becomes an item with an error, and the stream goes on. ROS bags (``.bag``, ``.mcap``, ROS 2
bag folders) are read by :mod:`wheelsink.bags`, imported only when a bag is among the inputs.
"""
from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .types import Measurement

__all__ = ["InputError", "FrameItem", "expand_inputs", "iter_frames", "count_frames",
           "CSV_COLUMNS", "measurement_row", "MeasurementWriter", "IMAGE_EXTENSIONS",
           "VIDEO_EXTENSIONS", "BAG_SUFFIXES"]

IMAGE_EXTENSIONS = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm"}
#: ROS 1 bags and MCAP files; a ROS 2 bag is also a folder holding ``metadata.yaml``
BAG_SUFFIXES = {".bag", ".mcap"}
VIDEO_EXTENSIONS = {".avi", ".mp4", ".mov", ".mkv", ".mjpg", ".mjpeg", ".webm", ".m4v", ".mpg", ".mpeg"}


class InputError(ValueError):
    """An input path that cannot be used at all (missing, empty folder, unknown kind)."""


@dataclass(frozen=True)
class FrameItem:
    index: int  #: running frame number over all inputs
    source: str  #: file name, "file.avi#12" for video frames, "camera:0#12", "run.bag#/cam/image#12"
    frame: np.ndarray | None
    error: str = ""
    time_s: float | None = None  #: capture time, s (a bag message's header stamp); None when unknown


def _is_bag(p: Path) -> bool:
    return (p / "metadata.yaml").is_file() if p.is_dir() else p.suffix.lower() in BAG_SUFFIXES


def expand_inputs(inputs) -> list[tuple[str, Path]]:
    """(kind, path) for each input, kind "image", "video" or "bag"; folders expand to their images
    sorted by name, a folder holding ``metadata.yaml`` is a ROS 2 bag.

    Raises InputError naming the path when it does not exist or holds no images.
    """
    out = []
    for item in inputs:
        p = Path(item)
        if not p.exists():
            raise InputError(f"{p}: no such file or folder")
        if _is_bag(p):
            out.append(("bag", p))
        elif p.is_dir():
            if any(f.suffix in (".db3", ".mcap") for f in p.iterdir()):
                raise InputError(f"{p}: looks like a ROS 2 bag without metadata.yaml "
                                 "(an interrupted recording? `ros2 bag reindex` writes it)")
            files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_EXTENSIONS)
            if not files:
                raise InputError(f"{p}: folder holds no images ({', '.join(sorted(IMAGE_EXTENSIONS))})")
            out.extend(("image", f) for f in files)
        elif p.suffix.lower() in VIDEO_EXTENSIONS:
            out.append(("video", p))
        else:
            out.append(("image", p))
    return out


def count_frames(expanded, topic: str | None = None) -> int | None:
    """Total frame count for a progress bar, or None when a video or bag does not say.

    ``topic`` is the bags' image topic (None: each bag's only one). Raises InputError for a bag
    that cannot be read or has no such topic (:func:`wheelsink.bags.resolve_topic`).
    """
    total = 0
    for kind, p in expanded:
        if kind == "image":
            total += 1
            continue
        if kind == "bag":
            from . import bags

            n = bags.count_messages(p, bags.resolve_topic(p, topic))
            if n <= 0:
                return None
            total += n
            continue
        cap = cv2.VideoCapture(str(p))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
        cap.release()
        if n <= 0:
            return None
        total += n
    return total


def _to_bgr8(frame: np.ndarray) -> np.ndarray:
    """8-bit BGR from what image files hold: grey, grey + alpha, BGRA, 16-bit."""
    if frame.dtype == np.uint16:  # machine-vision cameras: keep the top 8 bits
        frame = (frame >> 8).astype(np.uint8)
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.shape[2] == 2:
        return cv2.cvtColor(np.ascontiguousarray(frame[..., 0]), cv2.COLOR_GRAY2BGR)
    if frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    return frame


def _video_frames(path: Path, start: int) -> Iterator[FrameItem]:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        yield FrameItem(start, str(path), None, "cannot open video (unknown codec, empty or corrupt file)")
        return
    expected = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    n = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield FrameItem(start + n, f"{path}#{n}", frame)
            n += 1
    finally:
        cap.release()
    if n == 0:
        yield FrameItem(start, str(path), None, "video has no readable frames (empty or truncated)")
    elif expected > 0 and n < expected:
        yield FrameItem(start + n, f"{path}#{n}", None,
                        f"video ended after {n} of {expected} frames (truncated or corrupt)")


def _camera_frames(index: int) -> Iterator[FrameItem]:
    # OpenCV's V4L2 backend crashes the process on a negative index (-1: "any camera")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise InputError(f"--camera {index!r}: expected a camera index >= 0")
    cap = cv2.VideoCapture(index)
    if not cap.isOpened():
        raise InputError(f"camera {index}: cannot be opened")
    n = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                yield FrameItem(n, f"camera:{index}#{n}", None, "camera stopped delivering frames")
                return
            yield FrameItem(n, f"camera:{index}#{n}", frame)
            n += 1
    finally:
        cap.release()


def iter_frames(inputs=(), camera: int | None = None, topic: str | None = None) -> Iterator[FrameItem]:
    """Frames from image files, folders of images, videos, ROS bags, or a camera, in order.

    Parameters
    ----------
    inputs : list of paths
        Image files, folders of images, videos, ROS 1 ``.bag`` files, ``.mcap`` files and ROS 2
        bag folders (sqlite3 or mcap storage).
    camera : int, optional
        Read from this camera index instead (``inputs`` ignored).
    topic : str, optional
        The image topic (sensor_msgs/Image or CompressedImage) read from every bag; None takes
        each bag's only image topic.

    Returns
    -------
    Iterator of FrameItem. The inputs, and each bag's topic, are checked before the first frame
    (InputError naming the file and the topic), so a bad input stops before any output exists.
    """
    if camera is not None:
        if topic is not None:
            raise InputError(f"--topic {topic}: applies to bag inputs, not to --camera")
        return _camera_frames(camera)
    expanded = expand_inputs(inputs)
    topics = {}
    if any(kind == "bag" for kind, _ in expanded):
        from .bags import resolve_topic

        topics = {p: resolve_topic(p, topic) for kind, p in expanded if kind == "bag"}
    elif topic is not None:
        raise InputError(f"--topic {topic}: no bag among the inputs (a .bag or .mcap file or a ROS 2 bag folder)")
    return _file_frames(expanded, topics)


def _file_frames(expanded, topics: dict) -> Iterator[FrameItem]:
    n = 0
    for kind, p in expanded:
        if kind == "image":
            frame = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if frame is None:
                yield FrameItem(n, str(p), None, "cannot read image (unreadable, corrupt or not an image)")
            else:
                yield FrameItem(n, str(p), _to_bgr8(frame))
            n += 1
        else:
            if kind == "bag":
                from .bags import bag_frames

                items = bag_frames(p, topics[p], n)
            else:
                items = _video_frames(p, n)
            last = n - 1
            for item in items:
                last = item.index
                yield item
            n = last + 1


#: CSV columns: mm and degrees at this edge only, as the names say
CSV_COLUMNS = [
    "frame", "source", "method", "status", "reason", "sinkage_mm", "entry_angle_deg",
    "departure_angle_deg", "center_x_px", "center_y_px", "radius_px", "line_a", "line_b",
    "rim_inlier_fraction", "rim_residual_px", "line_residual_px", "boundary_points", "tracking",
    "time_ms", "sinkage_std_mm", "entry_angle_std_deg", "departure_angle_std_deg", "sinkage_bias_mm",
]


def _fmt(v, nd=4):
    if v is None or (isinstance(v, (float, np.floating)) and not math.isfinite(v)):
        return ""
    return f"{v:.{nd}f}"


def measurement_row(index: int, source: str, method: str, m: Measurement) -> dict:
    """One CSV row (strings) for a measurement."""
    ok = m.status == "ok"
    return {
        "frame": index, "source": source, "method": method, "status": m.status, "reason": m.reason,
        "sinkage_mm": _fmt(m.sinkage_m * 1e3) if ok else "",
        "entry_angle_deg": _fmt(math.degrees(m.entry_angle_rad), 3) if ok else "",
        "departure_angle_deg": _fmt(math.degrees(m.departure_angle_rad), 3) if ok else "",
        "center_x_px": _fmt(m.center_px[0], 3), "center_y_px": _fmt(m.center_px[1], 3),
        "radius_px": _fmt(m.radius_px, 3), "line_a": _fmt(m.line[0], 6), "line_b": _fmt(m.line[1], 3),
        "rim_inlier_fraction": _fmt(m.rim_inlier_fraction, 3),
        "rim_residual_px": _fmt(m.rim_residual_px, 3), "line_residual_px": _fmt(m.line_residual_px, 3),
        "boundary_points": m.boundary_points, "tracking": int(m.tracking), "time_ms": _fmt(m.time_ms, 3),
        "sinkage_std_mm": _fmt(m.sinkage_std_m * 1e3) if ok else "",
        "entry_angle_std_deg": _fmt(math.degrees(m.entry_angle_std_rad), 4) if ok else "",
        "departure_angle_std_deg": _fmt(math.degrees(m.departure_angle_std_rad), 4) if ok else "",
        "sinkage_bias_mm": _fmt(m.sinkage_bias_m * 1e3) if ok else "",
    }


class MeasurementWriter:
    """Writes one CSV row per frame and flushes it, so an interrupted run keeps valid rows."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "w", newline="")
        self._w = csv.DictWriter(self._fh, fieldnames=CSV_COLUMNS)
        self._w.writeheader()
        self._fh.flush()

    def write(self, row: dict):
        self._w.writerow(row)
        self._fh.flush()

    def close(self):
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
