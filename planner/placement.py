"""Estimates placed on a passability map: the placement rule of ``wheelsink map``.

One point per ``estimate.json`` file (the world point, map frame, m, where the probe measured
it). By default the estimate is the file's top level, the last soil segment's, the one
``wheelsink assess`` reads (``segment=K``: segment K of every file). With ``along_track_deg=H``
every soil segment of a file goes on the map: the file's point is where its last segment was
measured (the middle of that segment's ``estimate_x_span_m``, the carriage positions its estimate
speaks for, where the file has it: a closed segment's frames before the change's estimated start,
:attr:`terramech.segments.Segment.estimate_x_span_m`; else its ``x_span_m``, the positions it covers,
up to the frame the change was confirmed on, some of them the next soil's), and
segment k sits at ``at + (mid_k - mid_last) (cos H, sin H)``, H the heading of the carriage's +x
axis in the map frame (deg from the map's x axis). A segment without ``x_span_m`` (a log without
``x_m``) is then an error naming it; a segment without an estimate puts nothing on the map.

Beliefs come from the readers ``assess`` uses (:func:`planner.estimate_file.belief_from_json`,
:func:`planner.estimate_file.mixture_from_json`). Where the combine rule takes a file's class
mixture, the map holds the mixture moment-matched to one Gaussian
(:func:`planner.map.mixture_belief`, the map's rule for one cell holding two soils), so
``passability`` there can differ from ``assess``'s model average.
"""
from __future__ import annotations

import math
from pathlib import Path

__all__ = ["Placement", "placements_from_files", "parse_point"]


class Placement:
    """One belief at one world point: ``belief`` (SoilBelief), ``xy`` (m), ``label`` (file and segment)."""

    __slots__ = ("belief", "xy", "label")

    def __init__(self, belief, xy, label: str):
        self.belief, self.xy, self.label = belief, (float(xy[0]), float(xy[1])), label


def parse_point(text: str, flag: str = "--at") -> tuple[float, float]:
    from .errors import PlannerError

    try:
        parts = [float(v) for v in str(text).split(",")]
        if len(parts) != 2 or not all(math.isfinite(v) for v in parts):
            raise ValueError
    except ValueError:
        raise PlannerError(f"{flag} = {text!r} must be two finite numbers x,y in m") from None
    return parts[0], parts[1]


def _belief(path, segment, combine: str):
    """(belief, how) of one file's segment (None: the top level) by the --combine rule."""
    from .errors import PlannerError
    from .estimate_file import belief_from_json, mixture_from_json
    from .map import mixture_belief

    belief, _ = belief_from_json(path, segment)
    mixture = None if combine == "single" else mixture_from_json(path, segment)
    if combine == "mixture" and mixture is None:
        raise PlannerError(f"{path}: --combine mixture: the file has no class mixture for this segment "
                           "(wheelsink estimate --prior mix writes one for the last segment)")
    if mixture is not None:
        return mixture_belief(mixture), f"class mixture of {len(mixture)}, moment-matched"
    return belief, "estimate"


def placements_from_files(paths, points, *, segment: int | None = None, along_track_deg: float | None = None,
                          combine: str = "auto") -> list[Placement]:
    """The beliefs of estimate files at their world points, by the placement rule of this module.

    Parameters
    ----------
    paths : sequence of path
        ``estimate.json`` files of ``wheelsink estimate --out``.
    points : sequence of (x, y)
        One probe position per file, m.
    segment : int, optional
        Soil segment of every file (None: the last one, the file's top level).
    along_track_deg : float, optional
        Place every segment along the track at this heading, deg (module docstring).
    combine : {"auto", "single", "mixture"}
        As ``wheelsink assess --combine``; a mixture is moment-matched (:func:`planner.map.mixture_belief`).

    Raises
    ------
    planner.PlannerError
        A file that cannot be read, a count of points that is not one per file, a segment out of
        range or without ``x_span_m`` for ``along_track_deg``, naming the file.
    """
    import json

    from .errors import PlannerError

    paths, points = list(paths), list(points)
    if len(points) != len(paths):
        raise PlannerError(f"--at given {len(points)} times for {len(paths)} estimate files: one --at per file, "
                           "in the order of the files")
    if along_track_deg is not None and (segment is not None or not math.isfinite(along_track_deg)):
        raise PlannerError("--along-track-deg must be a finite heading in deg and places every segment: "
                           "not with --segment")
    out = []
    for path, xy in zip(paths, points):
        if along_track_deg is None:
            belief, how = _belief(path, segment, combine)
            which = "last segment" if segment is None else f"segment {segment}"
            out.append(Placement(belief, xy, f"{path} ({which}, {how})"))
            continue
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise PlannerError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
        segments = data.get("segments") if isinstance(data, dict) else None
        if not isinstance(segments, list) or not segments:
            belief, how = _belief(path, None, combine)  # one estimate for the whole log: at its --at
            out.append(Placement(belief, xy, f"{path} (the one estimate, {how})"))
            continue
        mids = []
        for k, seg in enumerate(segments):
            # the estimate's own span where the file has it: the segment's last frames before the
            # confirmed change are the next soil's, and its estimate is not of them
            span = (seg.get("estimate_x_span_m") or seg.get("x_span_m")) if isinstance(seg, dict) else None
            if not (isinstance(span, list) and len(span) == 2 and all(isinstance(v, (int, float)) for v in span)):
                raise PlannerError(f"{path}: segments[{k}] has no x_span_m (the log had no x_m): "
                                   "place its segments one by one with --segment K and their own --at")
            mids.append(0.5 * (float(span[0]) + float(span[1])))
        u = (math.cos(math.radians(along_track_deg)), math.sin(math.radians(along_track_deg)))
        for k, seg in enumerate(segments):
            if not isinstance(seg.get("estimate"), dict):
                continue
            belief, how = _belief(path, k, combine)
            d = mids[k] - mids[-1]
            out.append(Placement(belief, (xy[0] + d * u[0], xy[1] + d * u[1]),
                                 f"{path} (segment {k}, x {mids[k]:.3f} m along the track, {how})"))
    return out
