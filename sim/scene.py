"""The PyBullet probe scene: soil bin, limb with the probe wheel, camera, rut, ground truth.

Limb
----
A generated URDF with a fixed base and three joints, as the wheel-on-limb rig of the seed paper
(section 3) needs them:

* ``carriage`` (prismatic, x): the carriage moving forward, velocity-controlled to the scenario's
  speed v;
* ``vertical`` (prismatic, z): the force-controlled vertical axis. Its motor is off; every step
  the controller applies the generalised force ``m g - F_cmd - c dz/dt`` (gravity of the moving
  mass compensated, the normal force command pressing down, a little damping c), so at rest the
  soil carries exactly ``F_cmd``;
* ``axle`` (continuous, y): the driven wheel, velocity-controlled to omega = v / ((1 - s) R) for
  the slip command s. The slip in the truth is measured, s = 1 - v / (omega R) from the joint
  velocities.

Wheel-soil contact is the terramech model only: the wheel's collision cylinder has its pairs
with every soil tile switched off (``setCollisionFilterPair``), and each step the Wong-Reece
forces at the wheel's current penetration into the undisturbed surface ahead (z = -dz of the
vertical axis; theta2 from the rebound ratio; the measured slip; the patch under the wheel
centre) are applied with ``applyExternalForce`` (W up, DP forward, at the wheel centre) and
``applyExternalTorque`` (-T about the axle). Bullet clears them after each step.

Soil bin and rut
----------------
The bin is a heightfield cut into tiles along x (one soil patch per tile, its colour set per
tile). The rut is stamped into the height array at the camera rate: along the wheel's chord the
surface at the face plane falls linearly from the undisturbed level at the entry point to the
rebound height ``-(1 - lambda) z`` at the departure point, and stays at the rebound height
behind. Heights only ever go down. The tiles whose heights changed are removed and recreated
(pitfalls: ``replaceHeightfieldIndex`` does not refresh the rendered image).

Laterally the rut is flat over the wheel width plus 1.3 cm each side, so the soil against the
wheel's outer face is the stamped profile exactly, and its walls rise at 1:4, below the camera's
sight lines, so they never hide the face.
"""
from __future__ import annotations

import math
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .camera import LimbCamera
from .scenario import Scenario, load_scenario

__all__ = ["ProbeScene", "FrameTruth", "time_split"]

_GRAVITY = 9.81
_RUT_FLAT_HALF_M = 0.04  # half-width of the flat rut floor (wheel half-width 26.65 mm + 13 mm)
_RUT_WALL_SLOPE = 0.25
_BOARD_LIFT_M = 0.06
_TREAD_GREY = 38.0
#: soil tiles exist as bodies only within this distance of the wheel centre (the camera is fixed
#: to the limb and sees about +-0.35 m of the bin); the heights outside are kept in the array
TILE_WINDOW_M = 0.45
#: tiles within this distance of the wheel (|x - x_wheel| < R + margin) are drawn on the full grid:
#: all the soil the camera sees inside the wheel's circle, where the vision looks; the others,
#: beside and behind the wheel (undisturbed soil ahead, the rut floor behind), on every
#: COARSE_STRIDE-th node: a fifth of the triangles, which is what TinyRenderer's time grows with
#: once the fill is paid
FINE_MARGIN_M = 0.02
COARSE_STRIDE = 5
#: what TinyRenderer drew, under the scene's light, for a dark wall quad (0.16, 0.17, 0.19) behind
#: the bin; the frame's background pixels (depth at the far plane) get it instead, which gives the
#: same frame for a fifth of the render time (a wall filling a third of the frame costs 20 ms)
BACKDROP_RGB = (33, 35, 39)


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth at one frame time (SI; view quantities in wheel-plane view px).

    ``sinkage_m``, ``theta1_rad``, ``theta2_rad`` are the terramech contact geometry the forces
    were computed with (z = R (1 - cos theta1) below the undisturbed surface ahead). The
    ``line`` / ``view_*`` fields are the same contact seen by the camera: the least-squares line
    of the soil profile against the wheel face over the chord columns, ``view_sinkage_m`` its
    eq. (16) sinkage (r - l_p) / r R, and ``entry``/``departure_angle_rad`` its line-circle
    intersection angles -- what the WTB-WCP method measures. With a rut behind the wheel the
    boundary tilts, so ``view_sinkage_m`` < ``sinkage_m`` while the angles agree with theta1 and
    theta2 to the heightfield's discretisation.
    """

    time_s: float
    frame_index: int
    x_m: float  #: wheel centre, world x
    patch_index: int
    patch_name: str  #: soil name of the patch under the wheel centre
    in_contact: bool
    sinkage_m: float
    theta1_rad: float
    theta2_rad: float
    slip: float  #: measured 1 - v / (omega R), the one the forces used
    slip_command: float
    load_n: float  #: W applied on the last step
    drawbar_pull_n: float
    torque_nm: float
    normal_force_command_n: float
    carriage_speed_m_s: float
    wheel_speed_rad_s: float
    center_px: tuple[float, float]
    radius_px: float
    line: tuple[float, float]  #: (a, b) of y = a x + b, view px
    view_sinkage_m: float
    entry_angle_rad: float
    departure_angle_rad: float
    entry_point_px: tuple[float, float]
    departure_point_px: tuple[float, float]

    def probe_sample(self):
        """The noise-free :class:`terramech.ProbeSample` of this frame (terramech geometry)."""
        from terramech.stream import ProbeSample

        return ProbeSample(time_s=self.time_s, sinkage_m=self.sinkage_m, theta1_rad=self.theta1_rad,
                           theta2_rad=self.theta2_rad, load_n=self.load_n, slip=self.slip,
                           drawbar_pull_n=self.drawbar_pull_n, torque_nm=self.torque_nm,
                           status="ok" if self.in_contact else "not_in_contact")

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


class ProbeScene:
    """One run of the probe in its own PyBullet DIRECT client.

    Parameters
    ----------
    scenario : Scenario or path or None
        None loads the default scenario.
    seed : int, optional
        Overrides the scenario seed (it seeds the soil texture grain only; the physics is
        deterministic).

    Use ``step()`` at the physics rate, ``render()`` and ``truth()`` at the camera rate
    (``steps_per_frame`` steps apart), or ``advance_frame()`` for both. ``close()`` ends the client.
    """

    def __init__(self, scenario: Scenario | str | Path | None = None, seed: int | None = None, *,
                 start_settled: bool = True, all_tiles: bool = False):
        import pybullet as p

        self.p = p
        self.sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.seed = self.sc.seed if seed is None else int(seed)
        self.camera: LimbCamera = self.sc.make_camera()
        self.wheel = self.sc.wheel
        self.R = float(self.wheel.radius_m)
        self.steps_per_frame = self.sc.steps_per_frame
        self.all_tiles = bool(all_tiles)  # keep every tile as a body (tests; slower renders)
        self._tmp = Path(tempfile.mkdtemp(prefix="probe_scene_"))
        self.cid = p.connect(p.DIRECT)
        try:
            self._build(start_settled)
        except Exception:
            self.close()
            raise

    # -- construction ------------------------------------------------------------------------
    def _build(self, start_settled: bool):
        p, cid, sc = self.p, self.cid, self.sc
        p.resetSimulation(physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=sc.dt_s, numSubSteps=0, numSolverIterations=50,
                                    deterministicOverlappingPairs=1, physicsClientId=cid)
        p.setGravity(0, 0, -_GRAVITY, physicsClientId=cid)
        self.time_s = 0.0
        self.step_index = 0
        self.frame_index = 0
        self._applied = (0.0, 0.0, 0.0)
        self._state = None
        self._geometry = (0.0, 0.0, 0.0)
        self._slip_used = 0.0
        self._force_cmd = sc.normal_load_n
        self._slip_cmd = sc.slip_at(0.0)

        # soil grid
        nx = int(round((sc.bin_end_x_m - sc.bin_start_x_m) / sc.grid_m)) + 1
        ny = int(round(sc.bin_width_m / sc.lateral_grid_m)) + 1
        self.grid_x = sc.bin_start_x_m + sc.grid_m * np.arange(nx)
        self.grid_y = -0.5 * (ny - 1) * sc.lateral_grid_m + sc.lateral_grid_m * np.arange(ny)
        self.heights = np.zeros((nx, ny))
        self._tiles = self._tile_ranges()
        self._tile_bodies = [None] * len(self._tiles)
        self._tile_shapes = [None] * len(self._tiles)
        self._tile_strides = [0] * len(self._tiles)
        self._soil_textures = {}

        self._build_limb()
        self._wheel_texture()

        # start at the first patch's equilibrium for the first slip command
        z0, th2 = (0.0, 0.0)
        if start_settled:
            import terramech as tm

            sol = tm.solve_load(load_n=sc.normal_load_n, slip=self._slip_cmd, soil=sc.patches[sc.patch_index(0.0)].soil,
                                wheel=self.wheel, theta2_rad=None, rebound_height_ratio=sc.rebound_ratio)
            z0, th2 = float(sol.sinkage_m), float(sol.theta2_rad)
        v0 = sc.carriage_speed_m_s
        w0 = v0 / ((1.0 - self._slip_cmd) * self.R)
        p.resetJointState(self.limb, 0, 0.0, v0, physicsClientId=cid)
        p.resetJointState(self.limb, 1, -z0, 0.0, physicsClientId=cid)
        p.resetJointState(self.limb, 2, 0.0, w0, physicsClientId=cid)
        self._read_state()
        self._geometry = self.contact_now()
        self._dirty_rut = True
        if z0 > 0:
            # the wheel rolled in: a rut behind the start position
            h_r = -(1.0 - sc.rebound_ratio) * z0
            x_d = -self.R * math.sin(th2)
            self._stamp_profile(np.where(self.grid_x <= x_d, h_r, np.inf), force=True)
        self._stamp_rut()
        self._refresh_tiles(all_tiles=True)
        self._read_state()

    def _tile_ranges(self):
        sc = self.sc
        ranges = []
        for k, patch in enumerate(sc.patches):
            i0 = int(round((patch.from_m - sc.bin_start_x_m) / sc.grid_m))
            i1 = int(round((patch.to_m - sc.bin_start_x_m) / sc.grid_m))
            per = max(int(round(sc.tile_length_m / sc.grid_m)), 4)
            a = i0
            while a < i1:
                b = min(a + per, i1)
                ranges.append((a, b, k))  # nodes a..b inclusive (shared edge nodes)
                a = b
        return ranges

    def _build_limb(self):
        p, cid = self.p, self.cid
        R, b = self.R, float(self.wheel.width_m)
        m_total = self.sc.moving_mass_kg
        m_wheel = 0.6 * m_total
        m_slide = m_total - m_wheel
        ixx = m_wheel * (3 * R * R + b * b) / 12.0
        iyy = m_wheel * R * R / 2.0
        mesh = self._tmp / "wheel.obj"
        mesh.write_text(_wheel_obj(R, b, 256))
        urdf = f"""<?xml version="1.0"?>
<robot name="probe_limb">
  <link name="base"><inertial><mass value="0"/>\
<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="carriage"><inertial><mass value="5.0"/>\
<inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial></link>
  <link name="slide"><inertial><mass value="{m_slide:.17g}"/>\
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="wheel">
    <inertial><mass value="{m_wheel:.17g}"/>\
<inertia ixx="{ixx:.17g}" ixy="0" ixz="0" iyy="{iyy:.17g}" iyz="0" izz="{ixx:.17g}"/></inertial>
    <visual><geometry><mesh filename="{mesh.name}" scale="1 1 1"/></geometry></visual>
    <collision><origin rpy="1.5707963267948966 0 0"/>\
<geometry><cylinder radius="{R:.17g}" length="{b:.17g}"/></geometry></collision>
  </link>
  <joint name="carriage" type="prismatic"><parent link="base"/><child link="carriage"/>
    <axis xyz="1 0 0"/><limit lower="-100" upper="100" effort="100000" velocity="10"/></joint>
  <joint name="vertical" type="prismatic"><parent link="carriage"/><child link="slide"/>
    <origin xyz="0 0 {R:.17g}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="100000" velocity="10"/></joint>
  <joint name="axle" type="continuous"><parent link="slide"/><child link="wheel"/><axis xyz="0 1 0"/></joint>
</robot>
"""
        path = self._tmp / "probe_limb.urdf"
        path.write_text(urdf)
        self.limb = p.loadURDF(str(path), basePosition=[0.0, 0.0, 0.0], useFixedBase=True,
                               flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        for link in (-1, 0, 1, 2):
            p.changeDynamics(self.limb, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             physicsClientId=cid)
        p.setJointMotorControl2(self.limb, 1, p.VELOCITY_CONTROL, force=0.0, physicsClientId=cid)
        self.wheel_link = 2
        self.slide_link = 1
        # damping of the vertical axis: zeta * 2 sqrt(k m) at the first patch's equilibrium
        self._damping = self.sc.damping_ratio * 2.0 * math.sqrt(self._soil_stiffness() * m_total)

    def _soil_stiffness(self) -> float:
        import terramech as tm

        sc = self.sc
        soil = sc.patches[sc.patch_index(0.0)].soil
        loads = sc.normal_load_n * np.array([0.95, 1.05])
        sol = tm.solve_load(load_n=loads, slip=sc.slip_at(0.0), soil=soil, wheel=self.wheel, theta2_rad=None,
                            rebound_height_ratio=sc.rebound_ratio)
        return float(np.diff(loads)[0] / np.diff(sol.sinkage_m)[0])

    def _wheel_texture(self):
        import cv2

        img = wheel_face_texture(512)
        path = self._tmp / "wheel_face.png"
        cv2.imwrite(str(path), img)
        tex = self.p.loadTexture(str(path), physicsClientId=self.cid)
        self.p.changeVisualShape(self.limb, self.wheel_link, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1],
                                 physicsClientId=self.cid)

    # -- soil tiles ----------------------------------------------------------------------------
    def _soil_texture(self, k: int) -> int:
        """Texture of patch k: its colour with a fine seeded grain (std 4 %)."""
        if k not in self._soil_textures:
            import cv2

            rng = np.random.default_rng([self.seed, k])
            rgb = np.asarray(self.sc.patches[k].colour_rgb, float)
            grain = 1.0 + 0.04 * rng.standard_normal((128, 128, 1))
            img = np.clip(np.rint(rgb[::-1] * grain), 0, 255).astype(np.uint8)
            path = self._tmp / f"soil_{k}.png"
            cv2.imwrite(str(path), img)
            self._soil_textures[k] = self.p.loadTexture(str(path), physicsClientId=self.cid)
        return self._soil_textures[k]

    def _tile_visible(self, t: int) -> bool:
        """Tiles farther than TILE_WINDOW_M from the wheel centre are outside the limb camera's view."""
        a, b, _ = self._tiles[t]
        x = self._state["x"] if self._state else 0.0
        return self.grid_x[b] > x - TILE_WINDOW_M and self.grid_x[a] < x + TILE_WINDOW_M

    def _tile_stride(self, t: int) -> int:
        """Node stride along x of tile t as drawn now: 1 near the wheel, else the largest of
        COARSE_STRIDE .. 1 that divides the tile (its end nodes stay shared with its neighbours)."""
        a, b, _ = self._tiles[t]
        x = self._state["x"] if self._state else 0.0
        reach = self.R + FINE_MARGIN_M
        if self.all_tiles or (self.grid_x[b] > x - reach and self.grid_x[a] < x + reach):
            return 1
        return next(k for k in range(COARSE_STRIDE, 0, -1) if (b - a) % k == 0)

    def _refresh_tiles(self, all_tiles: bool = False, changed=None):
        """Recreate the changed tiles near the wheel and those whose resolution changes; drop
        tiles that left the camera window."""
        p, cid, sc = self.p, self.cid, self.sc
        ny = len(self.grid_y)
        for t, (a, b, k) in enumerate(self._tiles):
            want = self.all_tiles or self._tile_visible(t)
            stride = self._tile_stride(t)
            have = self._tile_bodies[t] is not None
            if have and (not want or all_tiles or stride != self._tile_strides[t]
                         or (changed is not None and changed[a:b + 1].any())):
                # (removeCollisionShape refuses heightfield shapes that a removed body used; they are small)
                p.removeBody(self._tile_bodies[t], physicsClientId=cid)
                self._tile_bodies[t] = self._tile_shapes[t] = None
                have = False
            if not want or have:
                continue
            h = self.heights[a:b + 1:stride]
            lo, hi = float(h.min()), float(h.max())
            shape = p.createCollisionShape(
                p.GEOM_HEIGHTFIELD, meshScale=[sc.grid_m * stride, sc.lateral_grid_m, 1.0],
                heightfieldData=h.ravel(order="F").tolist(), numHeightfieldRows=len(h),
                numHeightfieldColumns=ny, physicsClientId=cid)
            self._tile_strides[t] = stride
            x_mid = 0.5 * (self.grid_x[a] + self.grid_x[b])
            body = p.createMultiBody(0, shape, basePosition=[x_mid, 0.5 * (self.grid_y[0] + self.grid_y[-1]),
                                                             0.5 * (lo + hi)], physicsClientId=cid)
            p.changeVisualShape(body, -1, rgbaColor=[1, 1, 1, 1], textureUniqueId=self._soil_texture(k),
                                physicsClientId=cid)
            for link in (-1, 0, 1, 2):
                p.setCollisionFilterPair(self.limb, body, link, -1, 0, physicsClientId=cid)
            self._tile_bodies[t], self._tile_shapes[t] = body, shape

    def _stamp_profile(self, profile_x, force: bool = False):
        """Lower the rut floor to ``profile_x`` (height per x node, inf = no change); walls follow."""
        prof = np.asarray(profile_x, float)
        sel = np.isfinite(prof) & (prof < 0)
        if not sel.any():
            return np.zeros(len(self.grid_x), bool)
        depth = -prof[sel][:, None]  # (n, 1) > 0
        ay = np.abs(self.grid_y)[None, :]
        wall = np.clip(1.0 - (ay - _RUT_FLAT_HALF_M) * _RUT_WALL_SLOPE / np.maximum(depth, 1e-12), 0.0, 1.0)
        new = -depth * wall
        old = self.heights[sel]
        low = np.minimum(old, new)
        changed = np.zeros(len(self.grid_x), bool)
        changed[np.flatnonzero(sel)] = np.any(low < old, axis=1)
        self.heights[sel] = low
        return changed

    def _stamp_rut(self):
        """Stamp the current contact into the heights (chord ramp and rebound floor behind)."""
        z, th1, th2 = self._geometry
        changed = np.zeros(len(self.grid_x), bool)
        if z > 0:
            x = self._state["x"]
            x_e = x + self.R * math.sin(th1)
            x_d = x - self.R * math.sin(th2)
            h_r = -(1.0 - self.sc.rebound_ratio) * z
            back = x_d - 2.0 * self.sc.carriage_speed_m_s / self.sc.camera_rate_hz - 3 * self.sc.grid_m
            gx = self.grid_x
            prof = np.full(len(gx), np.inf)
            ramp = (gx >= x_d) & (gx <= x_e)
            prof[ramp] = h_r * (x_e - gx[ramp]) / max(x_e - x_d, 1e-12)
            prof[(gx >= back) & (gx < x_d)] = h_r
            changed = self._stamp_profile(prof)
        self._dirty_rut = False
        return changed

    def refresh_rut(self):
        """Stamp the current contact into the soil and recreate the tiles that changed."""
        self._refresh_tiles(changed=self._stamp_rut())

    def face_profile(self, x_world):
        """Soil height at the wheel's outer face plane, m, at world x (piecewise linear)."""
        y_f = self.camera.face_y_m
        j = int(np.searchsorted(self.grid_y, y_f)) - 1
        t = (y_f - self.grid_y[j]) / (self.grid_y[j + 1] - self.grid_y[j])
        col = (1 - t) * self.heights[:, j] + t * self.heights[:, j + 1]
        return np.interp(x_world, self.grid_x, col)

    # -- physics -------------------------------------------------------------------------------
    def _read_state(self):
        p = self.p
        js = p.getJointStates(self.limb, [0, 1, 2], physicsClientId=self.cid)
        (qx, vx), (qz, vz), (qa, wa) = ((s[0], s[1]) for s in js)
        self._state = {"x": qx, "z": qz, "vx": vx, "vz": vz, "angle": qa, "omega": wa}
        return self._state

    def step(self, normal_force_n: float | None = None, slip: float | None = None, *,
             speed_m_s: float | None = None, limb_slip: float | None = None):
        """One physics step with the limb's normal force command (N) and slip command.

        None takes the scenario's: ``drive.normal_load_n``, the slip schedule at this time and
        ``drive.carriage_speed_m_s`` (``speed_m_s=0`` holds the carriage: a static test; the
        wheel then does not turn either). ``limb_slip`` is the limb's slip command
        (:attr:`planner.SetpointCommand.slip`): taken where ``drive.slip_control`` is ``limb``
        and it is finite, else the schedule drives the slip (the default policy); an explicit
        ``slip`` overrides both. Returns the (W, DP, T) applied in this step.
        """
        import terramech as tm

        p, cid, sc = self.p, self.cid, self.sc
        F = sc.normal_load_n if normal_force_n is None else float(normal_force_n)
        if slip is not None:
            s_cmd = float(slip)
        elif sc.slip_control == "limb" and limb_slip is not None and math.isfinite(float(limb_slip)):
            s_cmd = float(limb_slip)
        else:
            s_cmd = sc.slip_at(self.time_s)
        if not 0.0 <= s_cmd < 0.95 or not math.isfinite(F) or F < 0:
            raise ValueError(f"step: slip command {s_cmd!r} must be in [0, 0.95) and the force {F!r} >= 0")
        self._force_cmd, self._slip_cmd = F, s_cmd
        st = self._state
        sink = -st["z"]  # penetration below the undisturbed surface ahead (z = 0)
        v, w = st["vx"], st["omega"]
        s_meas = 1.0 - v / (w * self.R) if w * self.R > 1e-9 else 0.0
        s_used = min(max(s_meas, 0.0), 0.95)
        patch = sc.patches[sc.patch_index(st["x"])]
        if sink > 0.0:
            th1 = math.acos(max(1.0 - sink / self.R, 0.0))
            th2 = float(tm.theta2_from_rebound(th1, sc.rebound_ratio))
            f = tm.wheel_forces(theta1_rad=th1, slip=s_used, soil=patch.soil, wheel=self.wheel, theta2_rad=th2)
            W, DP, T = float(f.load_n), float(f.drawbar_pull_n), float(f.torque_nm)
            self._geometry = (self.R * (1.0 - math.cos(th1)), th1, th2)
        else:
            W = DP = T = 0.0
            self._geometry = (0.0, 0.0, 0.0)
        self._applied = (W, DP, T)
        self._slip_used = s_used
        centre = [st["x"], 0.0, self.R + st["z"]]
        # the soil acts on the wheel: W up, DP forward at the centre, the resisting torque -T about the axle
        p.applyExternalForce(self.limb, self.wheel_link, [DP, 0.0, W], centre, p.WORLD_FRAME, physicsClientId=cid)
        p.applyExternalTorque(self.limb, self.wheel_link, [0.0, -T, 0.0], p.WORLD_FRAME, physicsClientId=cid)
        # force-controlled vertical axis: gravity compensated, F_cmd down, damping
        f_axis = sc.moving_mass_kg * _GRAVITY - F - self._damping * st["vz"]
        p.setJointMotorControl2(self.limb, 1, p.TORQUE_CONTROL, force=f_axis, physicsClientId=cid)
        v_cmd = sc.carriage_speed_m_s if speed_m_s is None else float(speed_m_s)
        p.setJointMotorControl2(self.limb, 0, p.VELOCITY_CONTROL, targetVelocity=v_cmd, force=1e5,
                                physicsClientId=cid)
        p.setJointMotorControl2(self.limb, 2, p.VELOCITY_CONTROL, targetVelocity=v_cmd / ((1.0 - s_cmd) * self.R),
                                force=1e4, physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
        self.step_index += 1
        self.time_s = self.step_index * sc.dt_s
        self._read_state()
        self._dirty_rut = True
        return self._applied

    def advance_frame(self, normal_force_n: float | None = None, slip: float | None = None):
        """``steps_per_frame`` steps, then the frame and its truth: (frame_bgr, FrameTruth)."""
        for _ in range(self.steps_per_frame):
            self.step(normal_force_n, slip)
        self.frame_index += 1
        frame = self.render()
        return frame, self.truth()

    def contact_now(self):
        """(sinkage_m, theta1_rad, theta2_rad) at the current state (the next step's forces)."""
        sink = -self._state["z"]
        if sink <= 0:
            return 0.0, 0.0, 0.0
        import terramech as tm

        th1 = math.acos(max(1.0 - sink / self.R, 0.0))
        return sink, th1, float(tm.theta2_from_rebound(th1, self.sc.rebound_ratio))

    # -- camera --------------------------------------------------------------------------------
    def limb_position(self):
        """World position of the limb frame (the wheel centre)."""
        return [self._state["x"], 0.0, self.R + self._state["z"]]

    def render(self) -> np.ndarray:
        """The camera frame, BGR uint8 (ER_TINY_RENDERER); refreshes the rut first if needed."""
        if self._dirty_rut:
            self._geometry = self.contact_now()
            self.refresh_rut()
        return self._render()

    def _render(self) -> np.ndarray:
        p, pose = self.p, self.sc.camera
        img = p.getCameraImage(pose.width_px, pose.height_px, self.camera.view_matrix(self.limb_position()),
                               self.camera.projection_matrix, renderer=p.ER_TINY_RENDERER, shadow=0,
                               lightDirection=[0.3, -1.0, 1.2], lightColor=[1, 1, 1], lightDistance=5.0,
                               lightAmbientCoeff=0.55, lightDiffuseCoeff=0.45, lightSpecularCoeff=0.0,
                               flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.cid)
        rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (pose.height_px, pose.width_px, 4))
        bgr = np.ascontiguousarray(rgba[:, :, 2::-1])
        bgr[np.reshape(np.asarray(img[3]), (pose.height_px, pose.width_px)) >= 1.0] = BACKDROP_RGB[::-1]
        return bgr

    def vision_config(self, **detection):
        """The wheelsink Config of this camera (closed-form homography, radius window)."""
        return self.camera.vision_config(radius_window_frac=self.sc.radius_window_frac, **detection)

    # -- ground truth --------------------------------------------------------------------------
    def truth(self) -> FrameTruth:
        """Ground truth of the current state (call after ``render()`` for the rendered rut)."""
        from wheelsink.geometry import contact_angles, sinkage_from_fit

        if self._dirty_rut:
            self.refresh_rut()
        st = self._state
        sink, th1, th2 = self.contact_now()
        cam = self.camera
        cx, cy = cam.center_view_px
        r = cam.radius_view_px
        s = cam.view_px_per_m
        zc = self.R + st["z"]
        W_view = cam.view_size_px[0]

        def profile_y(cols):
            return cy - s * (self.face_profile(st["x"] + (cols - cx) / s) - zc)

        cols = np.arange(max(math.ceil(cx - r), 0), min(math.floor(cx + r), W_view - 1) + 1, dtype=float)
        a, b = 0.0, float(profile_y(np.array([cx]))[0])
        for _ in range(10):
            pts = _chord(a, b, cx, cy, r, W_view)
            if pts is None or len(pts) < 2:
                break
            a_new, b_new = (float(v) for v in np.polyfit(pts, profile_y(pts), 1))
            done = np.array_equal(_chord(a_new, b_new, cx, cy, r, W_view), pts)
            a, b = a_new, b_new
            if done:
                break
        del cols
        ang = contact_angles((cx, cy), r, (a, b), "right")
        nan2 = (math.nan, math.nan)
        if ang is None:
            view_z, e1, e2, ep, dp = math.nan, math.nan, math.nan, nan2, nan2
        else:
            view_z = sinkage_from_fit((cx, cy), r, (a, b), self.R)
            e1, e2, ep, dp = ang[0], ang[1], tuple(map(float, ang[2])), tuple(map(float, ang[3]))
        k = self.sc.patch_index(st["x"])
        W, DP, T = self._applied
        return FrameTruth(
            time_s=self.time_s, frame_index=self.frame_index, x_m=st["x"], patch_index=k,
            patch_name=self.sc.patches[k].soil_name, in_contact=sink > 0, sinkage_m=sink, theta1_rad=th1,
            theta2_rad=th2, slip=self._slip_used, slip_command=self._slip_cmd, load_n=W, drawbar_pull_n=DP,
            torque_nm=T, normal_force_command_n=self._force_cmd, carriage_speed_m_s=st["vx"],
            wheel_speed_rad_s=st["omega"], center_px=(cx, cy), radius_px=r, line=(a, b), view_sinkage_m=view_z,
            entry_angle_rad=e1, departure_angle_rad=e2, entry_point_px=ep, departure_point_px=dp)

    # -- calibration board ---------------------------------------------------------------------
    def board_spec(self, board_path=None):
        """The ChArUco board of ``configs/boards/charuco_5x7.yaml`` placed in this scene's view:
        centred on the wheel centre, at the view's scale."""
        from configs import config_path
        from wheelsink.board import BoardSpec, load_board

        path = board_path or config_path("boards", "charuco_5x7.yaml")
        spec = load_board(path)
        w, h = spec.size_m
        s = self.camera.view_px_per_m
        cx, cy = self.camera.center_view_px
        return BoardSpec(squares_x=spec.squares_x, squares_y=spec.squares_y, square_m=spec.square_m,
                         marker_m=spec.marker_m, dictionary=spec.dictionary, legacy_pattern=spec.legacy_pattern,
                         origin_view_px=(cx - s * w / 2, cy - s * h / 2), view_px_per_m=s,
                         view_size_px=self.camera.view_size_px)

    def calibration_frame(self, spec=None, *, offset_m: float = 2e-4) -> np.ndarray:
        """A frame of the ChArUco board lying in the wheel plane (``offset_m`` in front of the face).

        The limb is lifted by 6 cm for the shot (the board reaches below the rim) and put back
        exactly (joint positions and velocities); call it before a run, not in the middle of one.
        """
        import cv2

        from wheelsink.board import render_board

        p, cid = self.p, self.cid
        spec = spec or self.board_spec()
        ppm, margin = 2000.0, 20
        img = render_board(spec, ppm, margin)
        path = self._tmp / "board.png"
        cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
        tex = p.loadTexture(str(path), physicsClientId=cid)
        hgt, wid = img.shape
        s = self.camera.view_px_per_m
        cx, cy = self.camera.center_view_px
        ox, oy = spec.origin_view_px

        def plane(u, v):  # board image pixel coordinate -> face-plane (X, Z); see render_transform
            xm, ym = (u - margin + 0.5) / ppm, (v - margin + 0.5) / ppm
            return (ox + s * xm - cx) / s, (cy - oy - s * ym) / s

        # TinyRenderer maps uv 0..1 onto texel centres 0..w-1: the quad spans the border texel centres
        corners = [plane(0, 0), plane(wid - 1, 0), plane(wid - 1, hgt - 1), plane(0, hgt - 1)]
        y_p = self.camera.face_y_m - offset_m
        verts = [[X, y_p, Z] for X, Z in corners]
        uvs = [[0, 1], [1, 1], [1, 0], [0, 0]]
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=[0, 2, 1, 0, 3, 2], uvs=uvs,
                                  normals=[[0, -1, 0]] * 4, physicsClientId=cid)
        saved = [p.getJointState(self.limb, j, physicsClientId=cid)[:2] for j in range(3)]
        p.resetJointState(self.limb, 1, saved[1][0] + _BOARD_LIFT_M, 0.0, physicsClientId=cid)
        self._read_state()
        body = p.createMultiBody(0, -1, vis, basePosition=self.limb_position(), physicsClientId=cid)
        p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=cid)
        try:
            frame = self._render()
        finally:
            p.removeBody(body, physicsClientId=cid)
            for j, (q, dq) in enumerate(saved):
                p.resetJointState(self.limb, j, q, dq, physicsClientId=cid)
            self._read_state()
        return frame

    # -- housekeeping --------------------------------------------------------------------------
    def close(self):
        if getattr(self, "cid", None) is not None:
            try:
                self.p.disconnect(physicsClientId=self.cid)
            except Exception:  # noqa: BLE001 - already gone
                pass
            self.cid = None
        if getattr(self, "_tmp", None) is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass


def _chord(a, b, cx, cy, r, width):
    from wheelsink.geometry import line_circle_intersections

    pts = line_circle_intersections((cx, cy), r, (a, b))
    if pts is None:
        return None
    lo, hi = max(math.ceil(pts[0, 0]), 0), min(math.floor(pts[1, 0]), width - 1)
    return np.arange(lo, hi + 1, dtype=float) if hi >= lo else None


# -- wheel mesh and texture ----------------------------------------------------------------------
def wheel_face_texture(size_px: int = 512) -> np.ndarray:
    """BGR texture of the wheel's outer face: the synthetic generator's look (spoked sticker,
    dark outline ring, thin concentric rings, rim band, hub, bolts, logo) without grousers, the
    disc filling the square; a band of 4 texels outside the disc repeats the rim colour, beyond
    it the dark tread grey (the corner texel is the tread's and the inner face's colour)."""
    import cv2

    from wheelsink import synth

    big = 2 * size_px
    c = (big - 1) / 2.0
    scene = synth.Scene(view_size_px=(big, big), center_px=(c, c), radius_px=big / 2.0, sinkage_px=-200.0,
                        rim_grey=205.0, face_grey=135.0, sticker_grey=240.0, grouser_count=0,
                        background_top_bgr=(_TREAD_GREY,) * 3, background_bottom_bgr=(_TREAD_GREY,) * 3,
                        background_texture=0.0, textures=False, soil_grain=0.0, soil_blob=0.0)
    img, _ = synth.render(scene)
    # Texture padding: TinyRenderer samples the rim vertices' texels, which straddle the disc
    # edge, so without it the face wears a ring blended towards the dark tread grey. That ring
    # read as the rim edge wherever the soil beside the wheel is lighter than it, and put the
    # rim 0.4-0.6 view px inside the true circle next to the soil. The band just outside the
    # disc repeats the rim colour from 1.5 px inside it.
    yy, xx = np.mgrid[0:big, 0:big].astype(np.float32)
    dx, dy = xx - c, yy - c
    rho = np.hypot(dx, dy)
    r_disc = big / 2.0
    band = (rho > r_disc - 1.5) & (rho < r_disc + 8.0)
    scale = np.where(band, (r_disc - 1.5) / np.maximum(rho, 1e-6), 1.0).astype(np.float32)
    padded = cv2.remap(img, c + dx * scale, c + dy * scale, cv2.INTER_LINEAR)
    img = np.where(band[..., None], padded, img)
    return cv2.resize(img, (size_px, size_px), interpolation=cv2.INTER_AREA)


def _wheel_obj(R: float, b: float, n: int, element_m: float = 0.004) -> str:
    """OBJ of the wheel (axis y): outer face (y = -b/2, textured), tread and inner face (tread grey).

    The faces are polar meshes of compact triangles (rings about ``element_m`` apart, the
    segment count doubling outwards up to ``n`` on the rim): TinyRenderer scans each triangle's
    bounding box, so a fan of long slivers would cost ~15x more fill than these. Triangles are
    counter-clockwise seen from outside (TinyRenderer culls back faces).
    """
    rings = [(0.0, 1)]
    r, count = 0.0, 8
    while r < R - 1e-12:
        count = min(n, max(count, 1 << int(math.ceil(math.log2(max(2 * math.pi * max(r, element_m) / element_m, 8))))))
        r = min(R, r + max(2 * math.pi * max(r, element_m) / count, element_m * 0.5))
        if R - r < 0.25 * element_m:
            r = R
        rings.append((r, count))
    rings[-1] = (R, n)
    if rings[-2][1] != n:  # the rim ring and the one inside it both carry n segments
        rings.insert(len(rings) - 1, (R - 0.5 * element_m, n))
    verts, tris = [], []
    ring_start = []
    for rad, cnt in rings:
        ring_start.append(len(verts))
        if rad == 0.0:
            verts.append((0.0, 0.0))
            continue
        t = 2 * np.pi * np.arange(cnt) / cnt
        verts += list(zip(rad * np.cos(t), rad * np.sin(t)))
    for k in range(1, len(rings)):
        (r0, n0), (_, n1) = rings[k - 1], rings[k]
        s0, s1 = ring_start[k - 1], ring_start[k]
        if r0 == 0.0:
            for i in range(n1):
                tris.append((s0, s1 + i, s1 + (i + 1) % n1))
            continue
        ratio = n1 // n0
        for i in range(n1):
            a0 = s0 + (i // ratio) % n0
            a1 = s0 + ((i + 1) // ratio) % n0 if ratio > 1 else s0 + (i + 1) % n0
            o0, o1 = s1 + i, s1 + (i + 1) % n1
            tris.append((a0, o0, o1))
            if a1 != a0:
                tris.append((a0, o1, a1))
    nv = len(verts)
    xz = np.array(verts)
    yo, yi = -b / 2, b / 2
    lines = ["# probe wheel"]
    lines += [f"v {x:.9g} {yo:.9g} {z:.9g}" for x, z in xz]
    lines += [f"v {x:.9g} {yi:.9g} {z:.9g}" for x, z in xz]
    lines += [f"vt {0.5 + 0.5 * x / R:.9g} {0.5 + 0.5 * z / R:.9g}" for x, z in xz]
    lines.append("vt 0.002 0.002")  # the tread grey corner of the texture
    tread_vt = nv + 1
    lines.append("vn 0 -1 0")
    lines.append("vn 0 1 0")
    rim0 = ring_start[-1]
    t = 2 * np.pi * np.arange(n) / n
    lines += [f"vn {math.cos(a):.9g} 0 {math.sin(a):.9g}" for a in t]
    faces = []
    for a, bb, c in tris:
        # outer face (seen from -y: x right, z up, so counter-clockwise in (x, z))
        faces.append(f"f {a + 1}/{a + 1}/1 {bb + 1}/{bb + 1}/1 {c + 1}/{c + 1}/1")
        # inner face, reversed
        faces.append(f"f {nv + a + 1}/{tread_vt}/2 {nv + c + 1}/{tread_vt}/2 {nv + bb + 1}/{tread_vt}/2")
    for i in range(n):
        j = (i + 1) % n
        o_i, o_j, i_i, i_j = rim0 + i + 1, rim0 + j + 1, nv + rim0 + i + 1, nv + rim0 + j + 1
        faces.append(f"f {o_i}/{tread_vt}/{3 + i} {i_j}/{tread_vt}/{3 + j} {o_j}/{tread_vt}/{3 + j}")
        faces.append(f"f {o_i}/{tread_vt}/{3 + i} {i_i}/{tread_vt}/{3 + i} {i_j}/{tread_vt}/{3 + j}")
    return "\n".join(lines + faces) + "\n"


def time_split(scenario=None, n_frames: int = 20) -> dict:
    """Milliseconds per simulated physics second, per render, per rut refresh (benchmark table)."""
    with ProbeScene(scenario) as scene:
        steps = scene.sc.rate_hz
        t = time.perf_counter()
        for _ in range(steps):
            scene.step()
        physics_ms = (time.perf_counter() - t) * 1e3
        rut, render = [], []
        for _ in range(n_frames):
            for _ in range(scene.steps_per_frame):
                scene.step()
            t = time.perf_counter()
            scene._geometry = scene.contact_now()
            scene.refresh_rut()
            rut.append(time.perf_counter() - t)
            t = time.perf_counter()
            scene._render()
            render.append(time.perf_counter() - t)
    return {"physics_ms_per_sim_s": physics_ms, "render_ms": 1e3 * float(np.median(render)),
            "rut_refresh_ms": 1e3 * float(np.median(rut)),
            "width_px": scene.sc.camera.width_px, "height_px": scene.sc.camera.height_px}
