"""Replay of a recorded robot session through the onboard chain (:class:`planner.onboard.OnboardChain`).

A session is either

- a bag (ROS 1 ``.bag``, ROS 2 bag folder with sqlite3 or mcap storage, or a bare ``.mcap``; read
  with rosbags through :mod:`wheelsink.bags`) holding the camera topic (sensor_msgs/Image or
  CompressedImage) and the limb's topics: geometry_msgs/WrenchStamped (normal load W, drawbar pull
  DP, wheel torque T), sensor_msgs/JointState (wheel angular speed omega) and nav_msgs/Odometry or
  sensor_msgs/JointState (carriage speed v and position x); or
- a folder of frames (image files, sorted by name) plus a force log, the CSV that ``wheelsink
  estimate --forces`` reads (:mod:`terramech.probe_log`: ``frame`` or ``time_s``, ``load_n``,
  ``slip``, optional ``drawbar_pull_n``, ``torque_nm``, ``x_m`` and 1-sigma columns).

Each frame is measured (:class:`wheelsink.Detector`, tracking as configured) and joined with the
limb samples nearest to it in time: per channel the sample closest to the frame's time, if within
``join_tolerance_s``; a channel with none leaves its readings NaN and the frame's ``limb_status``
says which (the estimator then rejects the frame and counts it: a status row, the stream goes on).
Times are header stamps, the bag's receive time where a stamp is zero or missing. Slip follows the
project's definition (driving s = 1 - v / (omega R) for omega R >= v, skid s = omega R / v - 1
below: DESIGN.md, :mod:`terramech.equations` module notes, Ishigami et al. 2007), with R the
probe wheel's radius (:func:`slip_from_speeds`).

Outputs (``out_dir``), those of ``wheelsink simulate`` without the truth columns: ``frames.csv``
(one row per frame: the measurement, the filtered geometry, the joined limb readings, flags, the
setpoint, P(go) and the verdict), ``estimates.csv`` (one row per solve), ``summary.json``,
``report.html`` (:func:`planner.report.write_report`, matplotlib only), and ``results.mcap``
(:mod:`planner.ros_messages`: per-frame measurement, limb sample, filtered geometry, assessment,
setpoint as geometry_msgs/WrenchStamped, each estimate with its covariance, each segment's decision
events (decided at x, lost, redecided, flipped) as they happen, and at the end the
passability map as nav_msgs/OccupancyGrid and grid_map_msgs/GridMap). The per-frame rows and
messages are written as they come; Ctrl-C (KeyboardInterrupt) stops the stream and writes every
output for the frames done (``summary.json`` says where it stopped).

Config: the measurement config (``wheelsink.load_config``'s YAML) with one more section,
``replay:`` (every key optional; errors name the file and the key)::

    replay:
      camera_topic: /probe/camera/image_raw  # image topic (default: the bag's only image topic)
      join_tolerance_s: 0.05                 # nearest limb sample within this of the frame time, s
      rate_hz: 10.0                          # frame times of a folder of frames (frame / rate_hz)
      frame_id: probe_wheel                  # header frame of the per-frame results
      wrench:                                # geometry_msgs/WrenchStamped
        topic: /probe/wrench                 # null: not recorded
        frame_id: ""                         # expected header.frame_id ("" takes any)
        load: -force.z                       # W = this component ([+-]force|torque.x|y|z), N
        drawbar_pull: force.x                # DP, N (null: not measured)
        torque: torque.y                     # T, N m (null: not measured)
      wheel_speed:                           # sensor_msgs/JointState
        topic: /probe/joint_states
        joint: probe_wheel_joint             # velocity of this joint = omega, rad/s
        sign: 1                              # -1 where the joint turns backwards when rolling forward
      carriage:                              # nav_msgs/Odometry, or sensor_msgs/JointState with joint:
        topic: /probe/odom
        axis: x                              # Odometry: v = twist.linear.<axis>, x = pose.position.<axis>
        joint: null                          # JointState: v = velocity, x = position of this joint
        sign: 1
      chain:                                 # the onboard chain (sim/loop.py builds the same)
        wheel: probe_wheel                   # terramech wheel library name or YAML
        rover: probe_rover                   # rover the verdicts are for (configs/rovers)
        prior: generic                       # generic, or a class prior (sand, loam, clay, simulant, default)
        window: 100
        solve_every: 5
        assess_every: 5
        slope_deg: 0.0                       # slope the assessment is for
        geometry_bias_share: 0.3             # run-constant share of the vision error variance (default:
                                             # wheelsink.uncertainty.BIAS_SHARE, measured on the closed loops)
        setpoint:
          probe_sinkage_limit_frac: 0.55     # the probe's own sinkage limit, fraction of R
          probe_sinkage_floor_frac: 0.06     # the load rises on soil that leaves less in view (0: off)
          excitation: verdict                # or until_resolved
          step_fraction: 0.3
          initial_force_n: null              # load at the start (null: the setpoint's floor)
      map:                                   # the passability map of the session's estimates
        resolution_m: 0.02
        influence_radius_m: 0.03             # an estimate reaches cells this close to the probe's path
        width_m: 0.06                        # across the track, centred on track_y_m
        margin_m: 0.1                        # unknown cells beyond the probed span along the track
        track_y_m: 0.0
        frame_id: map
      results:
        topic_prefix: /wheelsink
"""
from __future__ import annotations

import csv
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .onboard import SINKAGE_FLOOR_FRAC
from .report import round_json

__all__ = ["ReplayError", "ReplayConfig", "ReplaySetup", "load_replay_config", "replay_config_from_dict",
           "slip_from_speeds", "read_force_log", "replay_session", "ReplaySummary", "FRAME_COLUMNS",
           "bench_replay"]

NAN = float("nan")

#: frames.csv columns: simulate's, without the truth ones, plus the frame, its source, the limb
#: join and the verdict (SI units, as the names say).
FRAME_COLUMNS = ("frame", "source", "time_s", "x_m", "status", "reason", "limb_status", "meas_sinkage_m",
                 "meas_theta1_rad", "meas_theta2_rad", "meas_sinkage_std_m", "meas_theta1_std_rad",
                 "meas_theta2_std_rad", "meas_line_residual_px", "filt_sinkage_m", "filt_theta1_rad",
                 "filt_theta2_rad", "filt_sinkage_std_m", "filt_theta1_std_rad", "filt_theta2_std_rad", "load_n",
                 "drawbar_pull_n", "torque_nm", "wheel_speed_rad_s", "carriage_speed_m_s", "slip", "own_rut",
                 "accepted", "stale", "setpoint_n", "setpoint_mode", "p_go", "verdict", "segment", "new_segment",
                 "change_suspect", "change_ratio", "decided")

_AXIS = re.compile(r"^\s*([+-]?)\s*(force|torque)\.([xyz])\s*$")


class ReplayError(ValueError):
    """A session, config or force log that cannot be replayed; one line naming the file and key."""


# ----------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class ReplayConfig:
    """The ``replay:`` section (module docstring); axes are ``(force|torque, x|y|z, sign)``."""

    camera_topic: str | None = None
    join_tolerance_s: float = 0.05
    rate_hz: float = 10.0
    frame_id: str = "probe_wheel"
    wrench_topic: str | None = "/probe/wrench"
    wrench_frame_id: str = ""
    load_axis: tuple = ("force", "z", -1.0)
    drawbar_axis: tuple | None = ("force", "x", 1.0)
    torque_axis: tuple | None = ("torque", "y", 1.0)
    wheel_topic: str | None = "/probe/joint_states"
    wheel_joint: str = "probe_wheel_joint"
    wheel_sign: float = 1.0
    carriage_topic: str | None = "/probe/odom"
    carriage_axis: str = "x"
    carriage_joint: str | None = None
    carriage_sign: float = 1.0
    wheel: str = "probe_wheel"
    rover: str = "probe_rover"
    prior: str = "generic"
    window: int = 100
    solve_every: int = 5
    assess_every: int = 5
    slope_deg: float = 0.0
    geometry_bias_share: float | None = None  # None: wheelsink.uncertainty.BIAS_SHARE
    probe_sinkage_limit_frac: float = 0.55
    probe_sinkage_floor_frac: float = SINKAGE_FLOOR_FRAC
    excitation: str = "verdict"
    step_fraction: float = 0.3
    initial_force_n: float | None = None
    map_resolution_m: float = 0.02
    map_influence_radius_m: float = 0.03
    map_width_m: float = 0.06
    map_margin_m: float = 0.1
    track_y_m: float = 0.0
    map_frame_id: str = "map"
    topic_prefix: str = "/wheelsink"


@dataclass(frozen=True)
class ReplaySetup:
    """A replay config as loaded: the measurement config and the ``replay:`` section."""

    vision: object  # wheelsink.config.Config
    replay: ReplayConfig
    source: str = "<dict>"


def _text(sec, key, default, *, allow_none=False, allow_empty=False):
    value = sec.raw(key, default)
    if value is None and allow_none:
        return None
    if not isinstance(value, str) or not (value or allow_empty):
        what = "a text" + (" or null" if allow_none else "") + ("" if allow_empty else " (not empty)")
        sec.fail(sec.path(key), f"expected {what}, got {value!r}")
    return value


def _axis(sec, key, default, *, allow_none=True):
    value = sec.raw(key, default)
    if value is None and allow_none:
        return None
    if isinstance(value, tuple):  # the default
        return value
    m = _AXIS.match(value) if isinstance(value, str) else None
    if m is None:
        sec.fail(sec.path(key), f"expected a wrench component such as -force.z or torque.y, got {value!r}")
    return (m.group(2), m.group(3), -1.0 if m.group(1) == "-" else 1.0)


def _sign(sec, key):
    value = sec.raw(key, 1)
    if isinstance(value, bool) or value not in (1, -1):
        sec.fail(sec.path(key), f"expected 1 or -1, got {value!r}")
    return float(value)


def replay_config_from_dict(data, source: str = "<dict>") -> ReplayConfig:
    """Validate a ``replay:`` section given as a dict (None: every default).

    Raises
    ------
    wheelsink.config.ConfigError
        One line naming ``source`` and the key (``replay.wrench.load`` ...) and what was expected.
    """
    from wheelsink.config import _Section

    d = ReplayConfig()
    top = _Section(data, source, "replay")
    w = top.section("wrench")
    ws = top.section("wheel_speed")
    c = top.section("carriage")
    ch = top.section("chain")
    sp = ch.section("setpoint")
    mp = top.section("map")
    rs = top.section("results")
    excitation = sp.choice("excitation", ("verdict", "until_resolved"), d.excitation)
    cfg = ReplayConfig(
        camera_topic=_text(top, "camera_topic", d.camera_topic, allow_none=True),
        join_tolerance_s=top.number("join_tolerance_s", d.join_tolerance_s, positive=True, high=60.0),
        rate_hz=top.number("rate_hz", d.rate_hz, positive=True, high=10000.0),
        frame_id=_text(top, "frame_id", d.frame_id),
        wrench_topic=_text(w, "topic", d.wrench_topic, allow_none=True),
        wrench_frame_id=_text(w, "frame_id", d.wrench_frame_id, allow_empty=True),
        load_axis=_axis(w, "load", d.load_axis, allow_none=False),
        drawbar_axis=_axis(w, "drawbar_pull", d.drawbar_axis),
        torque_axis=_axis(w, "torque", d.torque_axis),
        wheel_topic=_text(ws, "topic", d.wheel_topic, allow_none=True),
        wheel_joint=_text(ws, "joint", d.wheel_joint),
        wheel_sign=_sign(ws, "sign"),
        carriage_topic=_text(c, "topic", d.carriage_topic, allow_none=True),
        carriage_axis=c.choice("axis", ("x", "y", "z"), d.carriage_axis),
        carriage_joint=_text(c, "joint", d.carriage_joint, allow_none=True),
        carriage_sign=_sign(c, "sign"),
        wheel=_text(ch, "wheel", d.wheel),
        rover=_text(ch, "rover", d.rover),
        prior=_text(ch, "prior", d.prior),
        window=ch.number("window", d.window, integer=True, low=1, high=100000),
        solve_every=ch.number("solve_every", d.solve_every, integer=True, low=1, high=100000),
        assess_every=ch.number("assess_every", d.assess_every, integer=True, low=1, high=100000),
        slope_deg=ch.number("slope_deg", d.slope_deg, low=-60.0, high=60.0),
        geometry_bias_share=ch.number("geometry_bias_share", None, low=0.0, high=0.999),
        probe_sinkage_limit_frac=sp.number("probe_sinkage_limit_frac", d.probe_sinkage_limit_frac, positive=True,
                                           high=1.0),
        probe_sinkage_floor_frac=sp.number("probe_sinkage_floor_frac", d.probe_sinkage_floor_frac, low=0.0,
                                           high=0.3),
        excitation=excitation,
        step_fraction=sp.number("step_fraction", d.step_fraction, low=0.0, high=0.99),
        initial_force_n=sp.number("initial_force_n", None, positive=True, high=1e5),
        map_resolution_m=mp.number("resolution_m", d.map_resolution_m, positive=True, high=100.0),
        map_influence_radius_m=mp.number("influence_radius_m", d.map_influence_radius_m, positive=True, high=1e3),
        map_width_m=mp.number("width_m", d.map_width_m, positive=True, high=1e4),
        map_margin_m=mp.number("margin_m", d.map_margin_m, low=0.0, high=1e4),
        track_y_m=mp.number("track_y_m", d.track_y_m, low=-1e6, high=1e6),
        map_frame_id=_text(mp, "frame_id", d.map_frame_id),
        topic_prefix=_text(rs, "topic_prefix", d.topic_prefix),
    )
    if not cfg.topic_prefix.startswith("/"):
        rs.fail(rs.path("topic_prefix"), f"expected a topic namespace starting with '/', got {cfg.topic_prefix!r}")
    for sec in (w, ws, c, sp, ch, mp, rs, top):
        sec.finish()
    return cfg


def load_replay_config(path) -> ReplaySetup:
    """The measurement config and its ``replay:`` section from one YAML file.

    Raises
    ------
    wheelsink.config.ConfigError
        Missing or unreadable file, not UTF-8, not YAML, or a bad key (named).
    """
    from wheelsink.config import read_yaml_file

    path = Path(path)
    data = read_yaml_file(path)
    return setup_from_dict(data, str(path))


def setup_from_dict(data, source: str = "<dict>") -> ReplaySetup:
    """:class:`ReplaySetup` of a parsed YAML mapping (see :func:`load_replay_config`)."""
    from wheelsink.config import ConfigError, config_from_dict

    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping (the measurement config with a replay: section)")
    rest = {k: v for k, v in data.items() if k != "replay"}
    replay = replay_config_from_dict(data.get("replay"), source)
    return ReplaySetup(vision=config_from_dict(rest, source=source), replay=replay, source=source)


# ----------------------------------------------------------------------------------------- limb
def slip_from_speeds(carriage_speed_m_s, wheel_speed_rad_s, radius_m):
    """Slip from the carriage speed v and the wheel's angular speed omega (arrays broadcast).

    The project's definition (DESIGN.md; :mod:`terramech.equations` module notes, after Ishigami
    et al. 2007, J. Field Robotics 24(3)): driving, omega R >= v: s = 1 - v / (omega R) in [0, 1);
    skid, omega R < v: s = omega R / v - 1 in (-1, 0); continuous at omega R = v. ``1 -
    terramech.equations.wong_slip(s) = v / (omega R)`` on both branches.

    Parameters
    ----------
    carriage_speed_m_s : array_like
        v, m/s (forward travel > 0).
    wheel_speed_rad_s : array_like
        omega, rad/s (rolling forward > 0).
    radius_m : float
        Wheel radius R, m.

    Returns
    -------
    ndarray (or float): NaN where not defined: backwards travel or wheel (v < 0 or omega < 0),
    the wheel at rest with the carriage (v = omega = 0), or non-finite inputs.
    """
    v = np.asarray(carriage_speed_m_s, dtype=float)
    w = np.asarray(wheel_speed_rad_s, dtype=float) * float(radius_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(w >= v, 1.0 - v / w, w / v - 1.0)
    s = np.where((v < 0) | (w < 0) | ((v == 0) & (w == 0)) | ~np.isfinite(v) | ~np.isfinite(w), np.nan, s)
    return s[()] if s.ndim == 0 else s


class _Channel:
    """Time-sorted samples of one limb channel; :meth:`nearest` joins one to a frame."""

    def __init__(self, name: str, width: int):
        self.name, self.width = name, width
        self._t: list[float] = []
        self._v: list[tuple] = []
        self.t = np.zeros(0)
        self.v = np.zeros((0, width))

    def add(self, t: float, values: tuple) -> None:
        self._t.append(t)
        self._v.append(values)

    def freeze(self) -> None:
        order = np.argsort(np.asarray(self._t, dtype=float), kind="stable")
        self.t = np.asarray(self._t, dtype=float)[order]
        self.v = np.asarray(self._v, dtype=float).reshape(-1, self.width)[order]

    def __len__(self) -> int:
        return int(self.t.size)

    def nearest(self, t: float, tolerance_s: float):
        """Values of the sample nearest to ``t`` within the tolerance, else None."""
        if not self.t.size or not math.isfinite(t):
            return None
        i = int(np.searchsorted(self.t, t))
        best = None
        for j in (i - 1, i):
            if 0 <= j < self.t.size and (best is None or abs(self.t[j] - t) < abs(self.t[best] - t)):
                best = j
        return self.v[best] if abs(self.t[best] - t) <= tolerance_s else None


def _component(wrench, axis) -> float:
    part, comp, sign = axis
    return sign * float(getattr(getattr(wrench, part), comp))


def _joint(msg, joint: str, field_name: str) -> float:
    names = list(msg.name)
    if joint not in names:
        raise ValueError(f"no joint {joint!r} (joints: {', '.join(names) or 'none'})")
    values = getattr(msg, field_name)
    i = names.index(joint)
    if len(values) <= i:
        raise ValueError(f"no {field_name} of joint {joint!r}")
    return float(values[i])


class _BagLimb:
    """The limb channels of a bag, read in one pass before the frames."""

    WRENCH, JOINTS, ODOM = "geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/JointState", "nav_msgs/msg/Odometry"

    def __init__(self, path: Path, cfg: ReplayConfig, topics: dict):
        self.cfg = cfg
        self.wrench = _Channel("wrench", 3)
        self.wheel = _Channel("wheel speed", 1)
        self.carriage = _Channel("carriage", 2)
        self.skipped: dict[str, int] = {}
        wanted = {}
        for label, topic, types in (("wrench", cfg.wrench_topic, (self.WRENCH,)),
                                    ("wheel_speed", cfg.wheel_topic, (self.JOINTS,)),
                                    ("carriage", cfg.carriage_topic, (self.ODOM, self.JOINTS))):
            if topic is None:
                continue
            if topic not in topics:
                listed = ", ".join(f"{t} ({m})" for t, m in topics.items()) or "none"
                raise ReplayError(f"{path}: no topic {topic!r} (replay.{label}.topic); topics: {listed}")
            if topics[topic] not in types:
                raise ReplayError(f"{path}: topic {topic!r} (replay.{label}.topic) is {topics[topic]}, "
                                  f"expected {' or '.join(types)}")
            if label == "carriage" and topics[topic] == self.JOINTS and not cfg.carriage_joint:
                raise ReplayError(f"{path}: topic {topic!r} is a JointState: give replay.carriage.joint")
            wanted.setdefault(topic, []).append(label)
        from wheelsink.bags import bag_messages

        for item in bag_messages(path, wanted):
            if item.topic is None:  # the bag broke off: keep what was read
                self._skip(item.error)
                break
            if item.msg is None:
                self._skip(item.error)
                continue
            t = item.stamp_s if item.stamp_s else item.log_time_s
            for label in wanted[item.topic]:
                try:
                    self._take(label, item.msgtype, item.msg, t)
                except (ValueError, TypeError, AttributeError) as exc:  # one bad message never ends the stream
                    self._skip(f"{label} on {item.topic}: {exc}")
        for ch in (self.wrench, self.wheel, self.carriage):
            ch.freeze()

    def _skip(self, reason: str) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1

    def _take(self, label: str, msgtype: str, msg, t: float) -> None:
        cfg = self.cfg
        if label == "wrench":
            frame = str(msg.header.frame_id)
            if cfg.wrench_frame_id and frame != cfg.wrench_frame_id:
                raise ValueError(f"wrench in frame {frame!r}, expected {cfg.wrench_frame_id!r} "
                                 "(replay.wrench.frame_id)")
            w = msg.wrench
            self.wrench.add(t, (_component(w, cfg.load_axis),
                                _component(w, cfg.drawbar_axis) if cfg.drawbar_axis else NAN,
                                _component(w, cfg.torque_axis) if cfg.torque_axis else NAN))
        elif label == "wheel_speed":
            self.wheel.add(t, (cfg.wheel_sign * _joint(msg, cfg.wheel_joint, "velocity"),))
        elif msgtype == self.ODOM:
            a = cfg.carriage_axis
            self.carriage.add(t, (cfg.carriage_sign * float(getattr(msg.twist.twist.linear, a)),
                                  cfg.carriage_sign * float(getattr(msg.pose.pose.position, a))))
        else:
            v = _joint(msg, cfg.carriage_joint, "velocity")
            try:
                x = _joint(msg, cfg.carriage_joint, "position")
            except ValueError:
                x = NAN
            self.carriage.add(t, (cfg.carriage_sign * v, cfg.carriage_sign * x))

    def counts(self) -> dict:
        return {"wrench": len(self.wrench), "wheel_speed": len(self.wheel), "carriage": len(self.carriage)}

    def join(self, t: float, radius_m: float):
        """(LimbSample fields, extra readings, limb status) at frame time ``t``."""
        tol = self.cfg.join_tolerance_s
        missing = []
        load = dp = torque = omega = v = x = NAN
        if self.cfg.wrench_topic is not None:
            w = self.wrench.nearest(t, tol)
            if w is None:
                missing.append("wrench")
            else:
                load, dp, torque = (float(u) for u in w)
        if self.cfg.wheel_topic is not None:
            s = self.wheel.nearest(t, tol)
            if s is None:
                missing.append("wheel speed")
            else:
                omega = float(s[0])
        if self.cfg.carriage_topic is not None:
            c = self.carriage.nearest(t, tol)
            if c is None:
                missing.append("carriage")
            else:
                v, x = (float(u) for u in c)
        slip = float(slip_from_speeds(v, omega, radius_m))
        status = "ok" if not missing else "no " + ", ".join(missing) + f" sample within {tol * 1e3:g} ms"
        fields = dict(load_n=load, slip=slip, drawbar_pull_n=dp, torque_nm=torque, x_m=x)
        return fields, {"wheel_speed_rad_s": omega, "carriage_speed_m_s": v}, status


#: force-log columns read as LimbSample fields (terramech.probe_log)
_LOG_FIELDS = ("load_n", "slip", "drawbar_pull_n", "torque_nm", "x_m", "load_std_n", "drawbar_pull_std_n",
               "torque_std_nm", "slip_std")


def read_force_log(path) -> list[dict]:
    """Rows of a force / slip log (:mod:`terramech.probe_log`'s columns) as dicts of floats (SI,
    NaN where empty or not a number), keyed as :class:`planner.onboard.LimbSample` plus ``frame``
    and ``time_s`` where the log has them.

    Raises
    ------
    ReplayError
        Unreadable file, not a CSV, no ``load_n`` / ``slip`` column, or neither ``frame`` nor
        ``time_s`` (the join key).
    """
    from terramech.probe_log import FORCE_COLUMNS

    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            cols = list(reader.fieldnames or [])
    except OSError as exc:
        raise ReplayError(f"{path}: cannot read the force log ({exc.strerror or exc})") from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ReplayError(f"{path}: not a CSV force log ({exc})") from None
    for col in FORCE_COLUMNS:
        if col not in cols:
            raise ReplayError(f"{path}: missing column {col!r} (force / slip log: load_n, slip, optional "
                              "drawbar_pull_n, torque_nm, x_m, 1-sigma columns; keyed by frame or time_s)")
    if "frame" not in cols and "time_s" not in cols:
        raise ReplayError(f"{path}: no join key: the force log needs a 'frame' or a 'time_s' column")

    def num(row, key):
        try:
            return float((row.get(key) or "").strip() or "nan")
        except ValueError:
            return NAN

    return [{key: num(row, key) for key in ("frame", "time_s", *_LOG_FIELDS) if key in cols} for row in rows]


class _LogLimb:
    """The limb side of a folder session: its force log, joined by frame number or by time."""

    def __init__(self, rows: list[dict], cfg: ReplayConfig):
        self.cfg = cfg
        self.by_frame = {int(r["frame"]): r for r in rows if math.isfinite(r.get("frame", NAN))}
        self.times = _Channel("force log", 1)
        self._rows = [r for r in rows if math.isfinite(r.get("time_s", NAN))]
        for i, r in enumerate(self._rows):
            self.times.add(r["time_s"], (float(i),))
        self.times.freeze()
        keyless = sum(1 for r in rows
                      if not (math.isfinite(r.get("frame", NAN)) or math.isfinite(r.get("time_s", NAN))))
        self.skipped = {"force log rows without frame or time_s": keyless} if keyless else {}

    def counts(self) -> dict:
        return {"force_log": max(len(self.by_frame), len(self.times))}

    def join(self, index: int, rate_hz: float):
        """(frame time, LimbSample fields, limb status) of frame ``index``."""
        row = self.by_frame.get(index) if self.by_frame else None
        t = index / rate_hz
        if row is None and not self.by_frame:
            k = self.times.nearest(t, self.cfg.join_tolerance_s)
            row = self._rows[int(k[0])] if k is not None else None
        if row is None:
            how = (f"frame {index}" if self.by_frame
                   else f"time {t:.3f} s (within {self.cfg.join_tolerance_s * 1e3:g} ms)")
            return t, {}, f"no force log row for {how}"
        if math.isfinite(row.get("time_s", NAN)):
            t = row["time_s"]
        return t, {key: row.get(key, NAN) for key in _LOG_FIELDS}, "ok"


# ----------------------------------------------------------------------------------------- replay
@dataclass
class ReplaySummary:
    """What :func:`replay_session` did.

    ``stopped_at``: None, or the line saying where an interrupted replay stopped. ``paths``: name
    -> written file. ``frames_per_s``: frames over the wall time of the stream (outputs at the end
    excluded).
    """

    frames: int = 0
    frames_planned: int | None = None
    statuses: dict = field(default_factory=dict)
    limb_joined: int = 0
    estimates: int = 0
    segments: int = 0
    verdict: str = "UNKNOWN"
    p_go: float = NAN
    interrupted: bool = False
    stopped_at: str | None = None
    wall_s: float = 0.0
    frames_per_s: float = NAN
    paths: dict = field(default_factory=dict)

    def line(self) -> str:
        parts = ", ".join(f"{k} {v}" for k, v in sorted(self.statuses.items()))
        p = f", P(go) {self.p_go:.3f}" if math.isfinite(self.p_go) else ""
        return (f"{self.frames} frames ({parts or 'none'}), {self.limb_joined} with limb samples, "
                f"{self.estimates} estimates in {self.segments} soil segments; last verdict {self.verdict}{p}; "
                f"{self.frames_per_s:.1f} frames/s")


def _is_bag(path: Path) -> bool:
    from wheelsink.io import BAG_SUFFIXES

    return (path / "metadata.yaml").is_file() if path.is_dir() else path.suffix.lower() in BAG_SUFFIXES


def _build_chain(setup: ReplaySetup):
    """The onboard chain of the config (:func:`planner.onboard.probe_chain`, as the simulator builds it)."""
    from terramech import SoilConfigError, TerramechError, load_wheel
    from terramech.priors import PRIOR_CLASSES
    from wheelsink.detector import Detector
    from wheelsink.uncertainty import BIAS_SHARE

    from . import PlannerError, load_rover
    from .onboard import probe_chain

    cfg = setup.replay
    try:
        wheel = load_wheel(cfg.wheel)
    except (SoilConfigError, TerramechError) as exc:
        raise ReplayError(f"{setup.source}: replay.chain.wheel: {exc}") from None
    if cfg.prior != "generic" and cfg.prior not in PRIOR_CLASSES:
        raise ReplayError(f"{setup.source}: key 'replay.chain.prior': expected generic or one of "
                          f"{', '.join(PRIOR_CLASSES)}, got {cfg.prior!r}")
    share = BIAS_SHARE if cfg.geometry_bias_share is None else cfg.geometry_bias_share
    try:
        return probe_chain(wheel, load_rover(cfg.rover), prior_name=cfg.prior, geometry_bias_share=share,
                           detector=Detector(setup.vision), sinkage_limit_frac=cfg.probe_sinkage_limit_frac,
                           sinkage_floor_frac=cfg.probe_sinkage_floor_frac,
                           excitation=cfg.excitation, step_fraction=cfg.step_fraction,
                           initial_force_n=cfg.initial_force_n, window=cfg.window, solve_every=cfg.solve_every,
                           assess_every=cfg.assess_every, slope_rad=math.radians(cfg.slope_deg))
    except PlannerError as exc:
        raise ReplayError(f"{setup.source}: replay.chain: {exc}") from None


def _session_items(session: Path, setup: ReplaySetup, forces, radius_m: float):
    """(items, total, limb) of a session: items yield (FrameItem, time_s, LimbSample fields,
    extra readings, limb status)."""
    from wheelsink.io import FrameItem, InputError, expand_inputs, iter_frames

    cfg = setup.replay
    if not session.exists():
        raise ReplayError(f"{session}: no such file or folder")
    if _is_bag(session):
        from wheelsink import bags

        if forces is not None:
            raise ReplayError(f"--forces {forces}: a bag session carries its limb topics (replay.wrench ...)")
        try:
            topic = bags.resolve_topic(session, cfg.camera_topic)
            topics = bags.topic_types(session)
            total = bags.count_messages(session, topic) or None
        except InputError as exc:
            raise ReplayError(str(exc)) from None
        limb = _BagLimb(session, cfg, topics)

        def items():
            n = 0
            for m in bags.bag_messages(session, (topic,)):
                source = f"{session}#{topic}#{n}"
                t = NAN if m.topic is None else (m.stamp_s or m.log_time_s)
                if m.msg is None:  # undecodable, or the bag broke off here
                    item = FrameItem(n, source, None, m.error)
                else:
                    try:
                        item = FrameItem(n, source, bags.frame_from_msg(m.msgtype, m.msg), time_s=t)
                    except Exception as exc:  # one bad message never ends the stream; its row says why
                        item = FrameItem(n, source, None, f"bad {m.msgtype} message: {type(exc).__name__}: {exc}")
                fields, extra, status = limb.join(t, radius_m)
                yield item, t, fields, extra, status
                n += 1

        return items(), total, limb
    if forces is None:
        raise ReplayError(f"{session}: a folder of frames needs its force log (--forces FORCES.csv)")
    limb = _LogLimb(read_force_log(forces), cfg)
    try:
        frames = iter_frames([session])
        total = len(expand_inputs([session]))
    except InputError as exc:
        raise ReplayError(str(exc)) from None

    def items():
        for item in frames:
            t, fields, status = limb.join(item.index, cfg.rate_hz)
            yield item, t, fields, {"wheel_speed_rad_s": NAN, "carriage_speed_m_s": NAN}, status

    return items(), total, limb


def replay_session(session, config, out_dir, *, forces=None, progress: bool = True, report: bool = True,
                   max_frames: int | None = None) -> ReplaySummary:
    """Run the onboard chain over a recorded session and write its outputs (module docstring).

    Parameters
    ----------
    session : path
        A bag (``.bag``, ``.mcap``, ROS 2 bag folder) or a folder of frames.
    config : path, dict or ReplaySetup
        The measurement config with its ``replay:`` section (:func:`load_replay_config`).
    out_dir : path
        Output folder (created).
    forces : path, optional
        The force log of a folder session.
    progress : bool
        A tqdm progress bar on stderr.
    report : bool
        Write ``report.html`` (matplotlib, about a second).
    max_frames : int, optional
        Stop after this many frames (a quick look at a long session).

    Returns
    -------
    ReplaySummary

    Raises
    ------
    ReplayError, wheelsink.config.ConfigError
        Bad session, config or force log, before any output is written (one line).
    """
    from . import ros_messages as rm

    if isinstance(config, ReplaySetup):
        setup = config
    elif isinstance(config, dict):
        setup = setup_from_dict(config)
    else:
        setup = load_replay_config(config)
    cfg = setup.replay
    session = Path(session)
    chain = _build_chain(setup)
    radius = float(chain.wheel.radius_m)
    items, total, limb = _session_items(session, setup, forces, radius)
    if max_frames is not None and total is not None:
        total = min(total, max_frames)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefix = cfg.topic_prefix.rstrip("/")
    topics = {f"{prefix}/{name}": rm.MSG_TYPES[name] for name in
              ("measurement", "limb", "filtered", "estimate", "passability", "decision", "setpoint", "map",
               "grid_map")}
    topic = {name: f"{prefix}/{name}" for name in rm.MSG_TYPES}
    writer = rm.ResultsWriter(out / "results.mcap", topics)
    try:
        return _stream(chain, items, total, writer, topic, out, session, setup, forces, limb, progress, report,
                       max_frames)
    finally:
        writer.close()  # idempotent: a failure anywhere still leaves a valid results.mcap


def _stream(chain, items, total, writer, topic, out, session, setup, forces, limb, progress, report, max_frames):
    """The frame loop of :func:`replay_session` and the outputs at its end."""
    from wheelsink.pipeline import measure_item  # the measure CLI's own bad-frame handling

    from . import ros_messages as rm
    from .onboard import LimbSample

    cfg = setup.replay
    frames = {c: [] for c in FRAME_COLUMNS}
    est_cols = ["time_s", "x_m", "segment", "samples_used", "solver_status"]
    estimates = {c: [] for c in est_cols}
    names = None
    summary = ReplaySummary(frames_planned=total)
    split = {"vision_s": 0.0, "estimation_s": 0.0, "planner_s": 0.0}
    chain_errors: dict[str, int] = {}
    assessments = {}  # segment -> the chain's last assessment in it
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)
    wall0 = time.perf_counter()
    last = None
    n_events = 0  # the chain's decision events written so far
    try:
        for item, t, fields, extra, limb_status in items:
            if max_frames is not None and summary.frames >= max_frames:
                break
            limb_sample = LimbSample(time_s=t, **{k: fields.get(k, NAN) for k in
                                                  ("load_n", "slip", "drawbar_pull_n", "torque_nm", "x_m",
                                                   "load_std_n", "drawbar_pull_std_n", "torque_std_nm", "slip_std")})
            t0 = time.perf_counter()
            m = measure_item(chain.detector, item)
            t1 = time.perf_counter()
            try:
                step = chain.step(limb_sample, measurement=m)
            except Exception as exc:  # noqa: BLE001 - one frame never ends the stream; counted and reported
                why = f"{type(exc).__name__}: {exc}"
                chain_errors[why] = chain_errors.get(why, 0) + 1
                step = None
            split["vision_s"] += t1 - t0
            row = _row(item, t, m, step, limb_sample, extra, limb_status)
            for c in FRAME_COLUMNS:
                frames[c].append(row[c])
            summary.frames += 1
            summary.statuses[m.status] = summary.statuses.get(m.status, 0) + 1
            summary.limb_joined += limb_status == "ok"
            k = item.index
            writer.write(topic["measurement"], t, rm.measurement_msg(t, cfg.frame_id, k, m))
            writer.write(topic["limb"], t, rm.limb_msg(t, cfg.frame_id, k, join_status=limb_status,
                                                       slip=limb_sample.slip, load_n=limb_sample.load_n,
                                                       drawbar_pull_n=limb_sample.drawbar_pull_n,
                                                       torque_nm=limb_sample.torque_nm, x_m=limb_sample.x_m, **extra))
            if step is not None:
                last = step
                split["estimation_s"] += step.estimation_s
                split["planner_s"] += step.planner_s
                writer.write(topic["filtered"], t, rm.filtered_msg(t, cfg.frame_id, k, step))
                if step.assessment is not None:
                    assessments[step.segment] = step.assessment
                    writer.write(topic["passability"], t,
                                 rm.passability_msg(t, cfg.frame_id, k, step.assessment, stale=step.stale))
                for event in chain.decisions[n_events:]:
                    writer.write(topic["decision"], t, rm.decision_msg(t, cfg.frame_id, k, event))
                n_events = len(chain.decisions)
                if step.command is not None:
                    writer.write(topic["setpoint"], t, rm.setpoint_msg(t, cfg.wrench_frame_id or cfg.frame_id,
                                                                       step.command.force_n, cfg.load_axis))
                if step.solved and step.estimate is not None:
                    est = step.estimate
                    writer.write(topic["estimate"], t, rm.estimate_msg(t, cfg.frame_id, k, step.segment, est))
                    if names is None:
                        names = tuple(est.names)
                        for name in names:
                            for key in (name, name + "_lo", name + "_hi"):
                                estimates[key] = []
                    for key, v in (("time_s", t), ("x_m", limb_sample.x_m), ("segment", step.segment),
                                   ("samples_used", est.samples_used), ("solver_status", est.solver_status)):
                        estimates[key].append(v)
                    for name in names:
                        lo, hi = est.interval(name)
                        estimates[name].append(est.value(name))
                        estimates[name + "_lo"].append(lo)
                        estimates[name + "_hi"].append(hi)
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        summary.interrupted = True
        # a row half appended when the signal came is dropped
        for log in (frames, estimates):
            n = min((len(v) for v in log.values()), default=0)
            for v in log.values():
                del v[n:]
        summary.frames = len(frames["frame"])
        t_last = frames["time_s"][-1] if frames["time_s"] else NAN
        summary.stopped_at = (f"interrupted after {summary.frames} of {total if total is not None else '?'} frames"
                              + (f" (last frame time {t_last:.3f} s)" if math.isfinite(t_last) else "")
                              + f"; the outputs in {out} hold those frames")
    finally:
        if bar is not None:
            bar.close()
        chain.detector.close()
    wall = time.perf_counter() - wall0
    summary.wall_s = wall
    summary.frames_per_s = summary.frames / wall if wall > 0 else NAN
    chain.close(solve_pending=False)
    if names is None:
        from terramech.estimate import PARAMETER_NAMES

        for name in PARAMETER_NAMES:
            for key in (name, name + "_lo", name + "_hi"):
                estimates[key] = []
    summary.estimates = len(estimates["time_s"])
    summary.segments = len(chain.segments)
    if last is not None and last.assessment is not None:
        summary.verdict, summary.p_go = last.assessment.verdict.name, float(last.assessment.p_go)
    t_end = frames["time_s"][-1] if frames["time_s"] else 0.0
    pmap, map_note = _session_map(chain, frames, cfg)
    if pmap is not None:
        _write_map(writer, topic, pmap, t_end, chain.model, cfg)
    summary.paths["results.mcap"] = writer.close()
    data = _summary_json(session, setup, summary, chain, split, limb, chain_errors, assessments, map_note, forces)
    summary.paths.update(_write_outputs(out, frames, estimates, data, report))
    return summary


def _num(v) -> float:
    return float(v) if v is not None else NAN


def _row(item, t, m, step, limb, extra, limb_status) -> dict:
    r = step.record if step is not None else None
    cmd = step.command if step is not None else None
    a = step.assessment if step is not None else None
    return dict(frame=item.index, source=item.source, time_s=t, x_m=limb.x_m, status=m.status,
                reason=m.reason if step is not None else f"{m.reason}; the chain failed on this frame".lstrip("; "),
                limb_status=limb_status, meas_sinkage_m=m.sinkage_m, meas_theta1_rad=m.entry_angle_rad,
                meas_theta2_rad=m.departure_angle_rad, meas_sinkage_std_m=m.sinkage_std_m,
                meas_theta1_std_rad=m.entry_angle_std_rad, meas_theta2_std_rad=m.departure_angle_std_rad,
                meas_line_residual_px=m.line_residual_px,
                filt_sinkage_m=_num(r.sinkage_m) if r else NAN, filt_theta1_rad=_num(r.theta1_rad) if r else NAN,
                filt_theta2_rad=_num(r.theta2_rad) if r else NAN,
                filt_sinkage_std_m=_num(r.sinkage_std_m) if r else NAN,
                filt_theta1_std_rad=_num(r.theta1_std_rad) if r else NAN,
                filt_theta2_std_rad=_num(r.theta2_std_rad) if r else NAN,
                load_n=limb.load_n, drawbar_pull_n=limb.drawbar_pull_n, torque_nm=limb.torque_nm,
                wheel_speed_rad_s=extra["wheel_speed_rad_s"], carriage_speed_m_s=extra["carriage_speed_m_s"],
                slip=limb.slip, own_rut=bool(step.own_rut) if step else False,
                accepted=bool(step.accepted) if step else False, stale=bool(step.stale) if step else False,
                setpoint_n=cmd.force_n if cmd else NAN, setpoint_mode=cmd.mode if cmd else "",
                p_go=step.p_go if step else NAN, verdict=a.verdict.name if a is not None else "UNKNOWN",
                segment=step.segment if step else -1, new_segment=bool(step.new_segment) if step else False,
                change_suspect=bool(step.change_suspect) if step else False,
                change_ratio=float(step.change_ratio) if step else NAN, decided=bool(step.decided) if step else False)


def _session_map(chain, frames: dict, cfg: ReplayConfig):
    """The passability map of the probed strip (None and why without one).

    Each segment whose estimate has :data:`planner.onboard.MIN_ASSESS_SAMPLES` samples and is not
    suspect (:func:`planner.passability.suspect_reasons`) is fused every cell along the span of
    positions its estimate speaks for (:attr:`terramech.segments.Segment.estimate_x_span_m`: a
    closed segment's frames before the change's estimated start, not the frames of the next soil
    it held until the change was confirmed), at ``track_y_m``, into the cells within ``influence_radius_m``:
    the ground the probe rolled over, so without the map's distance inflation (spreading an
    estimate beyond its track is the map builder's, :mod:`planner.map`). Cells of two segments
    (a seam) fuse both (covariance intersection, or the mixture of two soils). The slope table
    holds 0 and the configured slope (2.5 deg where that is 0): the layers are at that slope.
    """
    from .map import FusionConfig, PassabilityMap
    from .onboard import MIN_ASSESS_SAMPLES
    from .passability import PARAMETER_NAMES, suspect_reasons

    x = np.asarray(frames["x_m"], dtype=float)
    if not np.isfinite(x).any():
        return None, "no map: the session logs no carriage positions"
    usable = [s for s in chain.segments if s.estimate is not None and s.estimate.samples_used >= MIN_ASSESS_SAMPLES
              and not suspect_reasons(s.estimate) and s.estimate_x_span_m is not None]
    if not usable:
        return None, f"no map: no segment has an estimate of {MIN_ASSESS_SAMPLES} samples"
    res = cfg.map_resolution_m
    x0 = float(np.nanmin(x)) - cfg.map_margin_m
    nx = max(1, math.ceil((float(np.nanmax(x)) + cfg.map_margin_m - x0) / res))
    ny = max(1, math.ceil(cfg.map_width_m / res))
    y0 = cfg.track_y_m - 0.5 * ny * res
    slope = math.radians(cfg.slope_deg)
    bins = (min(0.0, slope), max(0.0, slope)) if slope != 0.0 else (0.0, math.radians(2.5))
    fusion = FusionConfig(influence_radius_m=cfg.map_influence_radius_m, spatial_std=(0.0,) * len(PARAMETER_NAMES))
    pmap = PassabilityMap(chain.model, (ny, nx), res, (x0, y0), frame_id=cfg.map_frame_id,
                          fusion=fusion, slope_bins_rad=bins)
    for seg in usable:
        lo, hi = seg.estimate_x_span_m
        n = max(1, math.ceil((hi - lo) / res))
        for xp in np.linspace(lo, hi, n + 1):
            pmap.add_estimate(seg.estimate, float(xp), cfg.track_y_m)
    return pmap, f"{len(usable)} segment estimates fused into {pmap.known_cells} cells"


def margin_layer(pmap, slope_rad: float) -> np.ndarray:
    """Smallest relative margin at each known cell's belief mean (NaN where unknown), (ny, nx)."""
    out = np.full(pmap.shape, np.nan, dtype=float)
    cache = {}
    for iy, ix in zip(*np.nonzero(pmap._slot >= 0)):
        belief = pmap.belief_at(int(ix), int(iy))
        key = belief.mean.tobytes() + belief.cov.tobytes()
        if key not in cache:
            cache[key] = float(pmap.model.predict_mean(belief, slope_rad).margin)
        out[iy, ix] = cache[key]
    return out


def _write_map(writer, topic: dict, pmap, t: float, model, cfg: ReplayConfig) -> None:
    from . import ros_messages as rm

    slope = math.radians(cfg.slope_deg)
    cost = pmap.costmap(slope)
    writer.write(topic["map"], t, rm.occupancy_grid_msg(t, pmap.frame_id, cost, pmap.resolution_m,
                                                              pmap.origin_xy))
    layers = {"p_go": pmap.p_go_layer(slope).astype(float), "cost": np.where(cost == 255, np.nan, cost.astype(float)),
              "margin": margin_layer(pmap, slope)}
    writer.write(topic["grid_map"], t, rm.grid_map_msg(t, pmap.frame_id, layers, pmap.resolution_m, pmap.origin_xy))


def _summary_json(session, setup, summary, chain, split, limb, chain_errors, assessments, map_note, forces) -> dict:
    from .onboard import decision_summary

    segments = []
    for s in chain.segments:
        a = assessments.get(s.index)
        entry = {"index": s.index, "start_time_s": round_json(s.start_time_s), "end_time_s": round_json(s.end_time_s),
                 "x_span_m": None if not math.isfinite(s.x_min_m) else [round_json(s.x_min_m), round_json(s.x_max_m)],
                 "estimate_x_span_m": (None if s.estimate_x_span_m is None
                                       else [round_json(v) for v in s.estimate_x_span_m]),
                 "samples": s.samples, "usable": s.usable,
                 "verdict": a.verdict.name if a is not None else "UNKNOWN",
                 "p_go": round_json(a.p_go, 4) if a is not None else None,
                 "reasons": list(a.reasons) if a is not None else ["no assessment in this segment"],
                 "estimate": s.estimate.as_dict() if s.estimate is not None else None}
        segments.append(entry)
    run = {"session": str(session), "config": setup.source, "forces": str(forces) if forces else None,
           "frames": summary.frames, "frames_planned": summary.frames_planned, "interrupted": summary.interrupted,
           "stopped_at": summary.stopped_at, "wall_s": round(summary.wall_s, 3),
           "frames_per_s": round_json(summary.frames_per_s, 4), "segments": len(chain.segments),
           **{k: round(v, 3) for k, v in split.items()}}
    return {"run": run, "statuses": dict(sorted(summary.statuses.items())), "limb": {
        "samples": limb.counts(), "frames_joined": summary.limb_joined, "skipped_messages": limb.skipped,
        "join_tolerance_s": setup.replay.join_tolerance_s}, "chain_errors": chain_errors,
        "final": {"verdict": summary.verdict, "p_go": round_json(summary.p_go, 4)}, "segments": segments,
        "decisions": decision_summary(chain.decisions), "map": map_note}



def _write_outputs(out: Path, frames: dict, estimates: dict, data: dict, report: bool) -> dict:
    """frames.csv, estimates.csv, summary.json (simulate's format) and report.html."""
    from planner.report import write_columns_csv

    paths = {name: write_columns_csv(out / name, table)
             for name, table in (("frames.csv", frames), ("estimates.csv", estimates))}
    (out / "summary.json").write_text(json.dumps(data, indent=2))
    paths["summary.json"] = out / "summary.json"
    if report and frames["frame"]:
        paths["report.html"] = _write_report(out / "report.html", frames, estimates, data)
    return paths


def _write_report(path: Path, frames: dict, estimates: dict, data: dict) -> Path:
    """The closed loop's report (planner.report) of the replay: segments stand where patches do."""
    from planner.report import write_report

    plot = {k: np.asarray(v) if k in ("source", "status", "reason", "limb_status", "setpoint_mode", "verdict")
            else np.asarray(v, dtype=float) for k, v in frames.items()}
    label = np.array([f"segment {int(k)}" for k in plot["segment"]])
    plot["patch"] = label
    est = {k: np.asarray(v) if k == "solver_status" else np.asarray(v, dtype=float) for k, v in estimates.items()}
    est["patch"] = np.array([f"segment {int(k)}" for k in est["segment"]])
    patches = [{"name": f"segment {s['index']}", "verdict_estimate": s["verdict"], "p_go": s["p_go"],
                "parameters": {} if s["estimate"] is None else _report_parameters(s["estimate"])}
               for s in data["segments"]]
    summary = {"run": data["run"], "patches": patches, "decisions": data.get("decisions", [])}
    return write_report(path, title="wheelsink replay: the onboard chain on a recorded session", frames=plot,
                        estimates=est, summary=summary, truth_by_patch={})


def _report_parameters(est: dict) -> dict:
    out = {}
    values = est.get("values") or {}
    for name, value in values.items():
        out[name] = {"estimate": value, "interval_2sigma": (est.get("interval_2sigma") or {}).get(name, ""),
                     "identifiable": bool((est.get("identifiable") or {}).get(name, False))}
    return out


# ----------------------------------------------------------------------------------------- bench
def bench_replay(n_frames: int = 60, distinct: int = 12, frame_size=(1280, 960), seed: int = 5, workdir=None):
    """Replay speed at ``frame_size`` with tracking on one core, for ``wheelsink bench``.

    A bag (ROS 2 MCAP) of ``n_frames`` JPEG frames (``distinct`` rendered geometries played back
    and forth, :func:`wheelsink.bench.rolling_stream`) and consistent limb topics (WrenchStamped,
    JointState, Odometry from :func:`terramech.simulate_stream` on a library soil) is replayed
    through :func:`replay_session`.

    Returns
    -------
    (header, rows) for :func:`wheelsink.bench.format_table`: frames/s of the stream (decode,
    vision, chain, results.mcap) and the seconds outside the stream (building the chain: imports,
    casadi; the map, CSVs and report at the end).
    """
    import tempfile

    from wheelsink.bench import pin_one_core

    pinned = pin_one_core()
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        from .session_bag import write_bench_bag

        bag, cfg = write_bench_bag(Path(tmp), n_frames=n_frames, distinct=distinct, frame_size=frame_size, seed=seed)
        t0 = time.perf_counter()
        s = replay_session(bag, cfg, Path(tmp) / "out", progress=False)
        total = time.perf_counter() - t0
    label = f"{frame_size[0]}x{frame_size[1]}"
    rows = [[label, f"{s.frames}", f"{s.frames_per_s:.1f}", f"{total - s.wall_s:.2f}", pinned]]
    return ["camera frame", "frames", "replay frames/s (tracking, one core)", "setup and outputs (s)", "cpu"], rows
