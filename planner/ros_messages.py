"""ROS 2 messages of the onboard chain's results, and the MCAP file they are written to.

The message definitions ship as ``.msg`` text in this package (``planner/msg/<package>/*.msg``)
and are registered with a rosbags type store built on the ROS 2 Humble standard types
(:func:`typestore`): ``wheelsink_msgs/msg/SinkageMeasurement``, ``LimbSample``,
``FilteredGeometry``, ``SoilEstimate``, ``Passability``, ``Decision``, and the ROS 2 grid_map package's
``grid_map_msgs/msg/GridMap`` and ``GridMapInfo`` (so a reader needs no grid_map install). Why
rosbags: it writes MCAP (and reads ROS 1 and ROS 2 bags) in pure Python, without a ROS install,
so the rover stack's logs are read and written the same way on a desk and on the rover.

Maps
----
The passability map leaves as

- ``nav_msgs/msg/OccupancyGrid``: nav2's conversion of a costmap to occupancy
  (``nav2_costmap_2d`` cost translation table): cost 0 -> 0 (free), 1-252 -> 1 + (97 (cost - 1))
  // 251 (graded 1-98), 253 -> 99 (inscribed), 254 -> 100 (lethal), 255 -> -1 (unknown). The
  costmap is :meth:`planner.PassabilityMap.costmap`: 255 where unknown, 254 where P(go) <= the
  no-go threshold, else round(252 (1 - P(go))). So a cell's occupancy is -1 where never probed,
  100 where P(go) <= no_go (0.05 by default), otherwise 1 + (97 (round(252 (1 - P)) - 1)) // 251,
  and 0 exactly where round(252 (1 - P)) = 0 (P(go) > 1 - 1/504): GO cells (P >= 0.95) are 0-5.
  Data row-major from cell (0, 0), rows along y, ``info.origin`` the corner of cell (0, 0).
- ``grid_map_msgs/msg/GridMap`` with layers ``p_go`` (P(go), NaN unknown), ``cost`` (the costmap
  above, NaN where unknown) and ``margin`` (the smallest relative margin at the cell belief's
  mean, positive inside the limits, :attr:`planner.passability.WheelPrediction.margin`), in
  grid_map's storage order (Fankhauser & Hutter 2016, A Universal Grid Map Library, in Robot
  Operating System (ROS) - The Complete Reference vol. 1, Springer, pp. 99-120): each layer a
  column-major float32 matrix of ``size_x`` rows by ``size_y`` columns (``layout.dim`` labels
  ``column_index``, ``row_index``), index (i, j) increasing towards -x and -y from the corner
  cell at (+x, +y), ``info.pose`` the centre of the map.
"""
from __future__ import annotations

import functools
import math
import shutil
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["MSG_PACKAGES", "MSG_TYPES", "typestore", "stamp", "header", "occupancy_from_cost", "grid_map_arrays",
           "measurement_msg", "limb_msg", "filtered_msg", "estimate_msg", "passability_msg", "decision_msg",
           "setpoint_msg",
           "occupancy_grid_msg", "grid_map_msg", "ResultsWriter"]

NAN = float("nan")
#: Packages whose ``.msg`` files ship in ``planner/msg``.
MSG_PACKAGES = ("wheelsink_msgs", "grid_map_msgs")
#: Message type of each results topic.
MSG_TYPES = {
    "measurement": "wheelsink_msgs/msg/SinkageMeasurement",
    "limb": "wheelsink_msgs/msg/LimbSample",
    "filtered": "wheelsink_msgs/msg/FilteredGeometry",
    "estimate": "wheelsink_msgs/msg/SoilEstimate",
    "passability": "wheelsink_msgs/msg/Passability",
    "decision": "wheelsink_msgs/msg/Decision",
    "setpoint": "geometry_msgs/msg/WrenchStamped",
    "map": "nav_msgs/msg/OccupancyGrid",
    "grid_map": "grid_map_msgs/msg/GridMap",
}


def _msg_texts() -> dict[str, str]:
    """Type name -> ``.msg`` text of every shipped definition."""
    root = resources.files("planner") / "msg"
    out = {}
    for package in MSG_PACKAGES:
        for entry in (root / package).iterdir():
            if entry.name.endswith(".msg"):
                out[f"{package}/msg/{entry.name[:-4]}"] = entry.read_text(encoding="utf-8")
    return out


@functools.lru_cache(maxsize=1)
def typestore():
    """The rosbags type store of the results: ROS 2 Humble's standard types plus the shipped
    ``.msg`` definitions (built once; ImportError without rosbags)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in _msg_texts().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def stamp(time_s: float):
    """``builtin_interfaces/msg/Time`` of ``time_s`` (s; NaN gives 0)."""
    t = float(time_s) if math.isfinite(time_s) else 0.0
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:  # rounding carried into the next second
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return typestore().types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nanosec)


def header(time_s: float, frame_id: str):
    """``std_msgs/msg/Header`` at ``time_s`` in ``frame_id``."""
    return typestore().types["std_msgs/msg/Header"](stamp=stamp(time_s), frame_id=str(frame_id))


def _f(value) -> float:
    return float(value) if value is not None else NAN


def _cov3(stds) -> np.ndarray:
    s = np.array([_f(v) for v in stds], dtype=float)
    return np.diag(s * s).ravel()


def measurement_msg(time_s: float, frame_id: str, frame: int, m):
    """``SinkageMeasurement`` of a :class:`wheelsink.Measurement` (diagonal covariance from its
    1-sigma figures: the vision gives no correlation)."""
    T = typestore().types[MSG_TYPES["measurement"]]
    return T(header=header(time_s, frame_id), frame=int(frame), status=str(m.status), reason=str(m.reason),
             sinkage_m=_f(m.sinkage_m), entry_angle_rad=_f(m.entry_angle_rad),
             departure_angle_rad=_f(m.departure_angle_rad),
             covariance=_cov3((m.sinkage_std_m, m.entry_angle_std_rad, m.departure_angle_std_rad)),
             line_residual_px=_f(m.line_residual_px), tracking=bool(m.tracking))


def limb_msg(time_s: float, frame_id: str, frame: int, *, load_n, drawbar_pull_n, torque_nm, wheel_speed_rad_s,
             carriage_speed_m_s, slip, x_m, join_status: str):
    """``LimbSample``: the limb readings joined to one frame (SI, NaN where missing)."""
    T = typestore().types[MSG_TYPES["limb"]]
    return T(header=header(time_s, frame_id), frame=int(frame), load_n=_f(load_n), drawbar_pull_n=_f(drawbar_pull_n),
             torque_nm=_f(torque_nm), wheel_speed_rad_s=_f(wheel_speed_rad_s),
             carriage_speed_m_s=_f(carriage_speed_m_s), slip=_f(slip), x_m=_f(x_m), join_status=str(join_status))


def filtered_msg(time_s: float, frame_id: str, frame: int, step):
    """``FilteredGeometry`` of a :class:`planner.onboard.ChainStep` (the filter's P[:3, :3])."""
    T = typestore().types[MSG_TYPES["filtered"]]
    r = step.record
    P = np.asarray(r.P, dtype=float)
    cov = P[:3, :3].ravel() if P.shape == (6, 6) else np.full(9, NAN)
    return T(header=header(time_s, frame_id), frame=int(frame), sinkage_m=_f(r.sinkage_m), theta1_rad=_f(r.theta1_rad),
             theta2_rad=_f(r.theta2_rad), covariance=np.ascontiguousarray(cov), updated=bool(r.updated),
             reason=str(r.reason), own_rut=bool(step.own_rut), accepted=bool(step.accepted), stale=bool(step.stale),
             segment=int(step.segment), new_segment=bool(step.new_segment))


def estimate_msg(time_s: float, frame_id: str, frame: int, segment: int, est):
    """``SoilEstimate`` of a :class:`terramech.estimate.SoilEstimate` (covariances row-major)."""
    from terramech.coordinates import COORDINATE_NAMES

    T = typestore().types[MSG_TYPES["estimate"]]
    arr = lambda v: np.ascontiguousarray(np.asarray(v, dtype=float).ravel())  # noqa: E731
    return T(header=header(time_s, frame_id), frame=int(frame), segment=int(segment), names=[str(n) for n in est.names],
             values=arr(est.values), covariance=arr(est.covariance), coordinates=list(COORDINATE_NAMES),
             est_values=arr(est.est_values), est_covariance=arr(est.est_covariance),
             identifiable=np.asarray(est.identifiable, dtype=bool).ravel(), std_ratio=arr(est.std_ratio),
             width_m=_f(est.width_m), samples_used=int(est.samples_used), solver_status=str(est.solver_status),
             success=bool(est.success), model_mismatch=bool(est.model_mismatch))


def passability_msg(time_s: float, frame_id: str, frame: int, assessment, *, stale: bool):
    """``Passability`` of a :class:`planner.passability.Assessment`."""
    T = typestore().types[MSG_TYPES["passability"]]
    a = assessment
    margins = a.margins or {}
    return T(header=header(time_s, frame_id), frame=int(frame), verdict=int(a.verdict), verdict_name=a.verdict.name,
             p_go=_f(a.p_go), slope_rad=_f(a.slope_rad), binding=str(a.binding),
             margin_slip=_f(margins.get("slip")), margin_sinkage=_f(margins.get("sinkage")),
             margin_torque=_f(margins.get("torque")), stale=bool(stale), reasons=[str(r) for r in a.reasons])


def decision_msg(time_s: float, frame_id: str, frame: int, event):
    """``Decision`` of a :class:`planner.onboard.DecisionEvent` (``frame``: the log's frame index)."""
    T = typestore().types[MSG_TYPES["decision"]]
    return T(header=header(time_s, frame_id), frame=int(frame), segment=int(event.segment), kind=str(event.kind),
             verdict=str(event.verdict), x_m=_f(event.x_m), p_go=_f(event.p_go), reason=str(event.reason))


def setpoint_msg(time_s: float, frame_id: str, force_n: float, axis: tuple[str, str, float]):
    """``geometry_msgs/msg/WrenchStamped`` of the normal-force setpoint: ``force_n`` on the wrench
    component that carries the load, ``axis = (force|torque, x|y|z, sign)`` (the replay config's
    ``wrench.load``), so the limb's controller reads it in its force sensor's own convention."""
    t = typestore().types
    vec = {"force": {"x": 0.0, "y": 0.0, "z": 0.0}, "torque": {"x": 0.0, "y": 0.0, "z": 0.0}}
    part, comp, sign = axis
    vec[part][comp] = sign * float(force_n)
    V = t["geometry_msgs/msg/Vector3"]
    wrench = t["geometry_msgs/msg/Wrench"](force=V(**vec["force"]), torque=V(**vec["torque"]))
    return t[MSG_TYPES["setpoint"]](header=header(time_s, frame_id), wrench=wrench)


#: nav2_costmap_2d's cost -> occupancy translation table (module docstring).
_COST_TO_OCCUPANCY = np.empty(256, dtype=np.int8)
_COST_TO_OCCUPANCY[0] = 0
_COST_TO_OCCUPANCY[1:253] = 1 + (97 * (np.arange(1, 253) - 1)) // 251
_COST_TO_OCCUPANCY[253], _COST_TO_OCCUPANCY[254], _COST_TO_OCCUPANCY[255] = 99, 100, -1


def occupancy_from_cost(cost) -> np.ndarray:
    """Occupancy (int8, -1 unknown, 0 free, 1-98 graded, 99 inscribed, 100 lethal) of a nav2
    costmap (uint8: 0 free ... 252 graded, 253 inscribed, 254 lethal, 255 unknown)."""
    return _COST_TO_OCCUPANCY[np.asarray(cost, dtype=np.uint8)]


def _pose(x: float, y: float):
    t = typestore().types
    return t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                                       orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))


def occupancy_grid_msg(time_s: float, frame_id: str, cost, resolution_m: float, origin_xy):
    """``nav_msgs/msg/OccupancyGrid`` of a costmap (ny, nx) whose cell (0, 0) has its corner at
    ``origin_xy`` (rows along y, :mod:`planner.map`)."""
    t = typestore().types
    occ = occupancy_from_cost(cost)
    ny, nx = occ.shape
    info = t["nav_msgs/msg/MapMetaData"](map_load_time=stamp(time_s), resolution=float(resolution_m), width=nx,
                                         height=ny, origin=_pose(*origin_xy))
    return t[MSG_TYPES["map"]](header=header(time_s, frame_id), info=info, data=occ.ravel().copy())


def grid_map_arrays(layer) -> np.ndarray:
    """A map layer (ny, nx), cell (iy, ix) at x = ox + (ix + 1/2) r, y = oy + (iy + 1/2) r, as
    grid_map's column-major data: element (i, j) (i towards -x, j towards -y from the (+x, +y)
    corner) at ``j size_x + i``, i.e. ``layer[ny - 1 - j, nx - 1 - i]``."""
    return np.ascontiguousarray(np.asarray(layer, dtype=np.float32)[::-1, ::-1]).ravel()


def grid_map_msg(time_s: float, frame_id: str, layers: dict, resolution_m: float, origin_xy):
    """``grid_map_msgs/msg/GridMap`` of equal-shape (ny, nx) layers (module docstring)."""
    t = typestore().types
    arrays = {name: np.asarray(v, dtype=float) for name, v in layers.items()}
    ny, nx = next(iter(arrays.values())).shape
    r = float(resolution_m)
    ox, oy = (float(v) for v in origin_xy)
    info = t["grid_map_msgs/msg/GridMapInfo"](resolution=r, length_x=nx * r, length_y=ny * r,
                                              pose=_pose(ox + 0.5 * nx * r, oy + 0.5 * ny * r))
    Dim = t["std_msgs/msg/MultiArrayDimension"]
    layout = t["std_msgs/msg/MultiArrayLayout"](dim=[Dim(label="column_index", size=ny, stride=ny * nx),
                                                     Dim(label="row_index", size=nx, stride=nx)], data_offset=0)
    data = [t["std_msgs/msg/Float32MultiArray"](layout=layout, data=grid_map_arrays(a)) for a in arrays.values()]
    return t[MSG_TYPES["grid_map"]](header=header(time_s, frame_id), info=info, layers=list(arrays), basic_layers=[],
                                    data=data, outer_start_index=0, inner_start_index=0)


class ResultsWriter:
    """``results.mcap``: a ROS 2 MCAP file written with rosbags' rosbag2 writer.

    rosbags writes a bag folder (``metadata.yaml`` and ``<folder>.mcap``); the MCAP file carries
    the metadata itself, so the file alone is the result: it is written into a hidden folder beside
    ``path`` and moved there on :meth:`close`. Messages are written as they come (CDR), so an
    interrupted replay that closes the writer keeps every message so far in a valid file.

    Parameters
    ----------
    path : path of the ``.mcap`` file (replaced if it exists).
    topics : dict
        Topic -> message type, the connections to open.
    """

    def __init__(self, path, topics: dict):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        self._folder = self.path.parent / f".{self.path.stem}.part"
        if self._folder.exists():  # the leftover of a run that was killed
            shutil.rmtree(self._folder)
        self._writer = Writer(self._folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        store = typestore()
        self._store = store
        self._conns = {topic: (self._writer.add_connection(topic, msgtype, typestore=store), msgtype)
                       for topic, msgtype in topics.items()}
        self.counts = {topic: 0 for topic in topics}

    def write(self, topic: str, time_s: float, msg) -> None:
        """Write ``msg`` on ``topic`` with log time ``time_s`` (s; negative or NaN: 0)."""
        conn, msgtype = self._conns[topic]
        t_ns = int(round(time_s * 1e9)) if math.isfinite(time_s) and time_s > 0 else 0
        self._writer.write(conn, t_ns, self._store.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1

    def close(self) -> Path:
        """Finish the file (summary, index) and move it to :attr:`path`; returns the path."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()
            shutil.move(str(self._folder / f"{self._folder.name}.mcap"), str(self.path))
            shutil.rmtree(self._folder, ignore_errors=True)
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
