"""The Franka Panda, loaded once: Pinocchio kinematics, coal capsules, meshes and the joint limits.

Source: example-robot-data's ``panda_collision.urdf``, whose collision geometry is 13 cylinders (each with two
end spheres). Each cylinder becomes ONE ``coal.Capsule(radius, 2 * halfLength)``: coal takes the full length,
and a known upstream loader passes the half length, silently shortening every capsule (tested against the
URDF). The two fingers are locked (default fully open, the conservative width), so the model has 7 joints.
The robot base pose (cell file ``[robot] base_position_m`` / ``base_rpy_deg``) is baked into the model, so
every placement this module returns is in the world frame. ``derated`` gives the same Panda with lower joint
velocity, acceleration and jerk limits (cell file ``[robot] limit_fraction``): what a real robot is planned
within, so that its commands keep a margin below the limits the robot enforces.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import RobotBridgeError

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
EE_FRAME = "panda_hand_tcp"

# libfranka include/franka/rate_limiting.h (docs/facts.md, Franka Panda limits).
V_MAX_RADPS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
A_MAX_RADPS2 = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
J_MAX_RADPS3 = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
# Franka's documented "ready" pose (elbow up, hand down).
Q_READY_RAD = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])

# Where the Panda's base (panda_link0) stands in the world when a cell file's [robot] table leaves a key
# out: on its table (top at 0.75 m) 0.6 m from the room centre along +y, its +x facing world -y. The one
# definition: the cell parser, the simulator and the runtime all take it from here.
DEFAULT_BASE_POSITION_M = (0.0, 0.6, 0.75)
DEFAULT_BASE_RPY_DEG = (0.0, 0.0, -90.0)
# The fraction of those limits a real Panda is planned within when the cell file does not say
# (`hrc_localizer.runtime.inputs`; docs/robot_bridge.md, "Limits on a real robot"). libfranka's own rate
# limiter keeps commands below each limit minus 1e-3, and the velocity limit also 3 lost packets of full
# acceleration below (2.1 % for joint 1); a stop planned at exactly the limit sits on them. 0.9 leaves
# headroom for both and for a measured state that lags the command.
REAL_ROBOT_LIMIT_FRACTION = 0.9


def share_dir() -> str:
    """``.../cmeel.prefix/share``: the package dir for ``package://example-robot-data/...`` URIs."""
    import pinocchio as pin

    # pinocchio lives in cmeel.prefix/lib/python3.X/site-packages/pinocchio
    prefix = os.path.abspath(os.path.join(os.path.dirname(pin.__file__), *[".."] * 4))
    d = os.path.join(prefix, "share")
    if not os.path.isdir(os.path.join(d, "example-robot-data")):
        raise RobotBridgeError(f"example-robot-data not found under {d} (pip install example-robot-data)")
    return d


def collision_urdf_path() -> str:
    return os.path.join(share_dir(), "example-robot-data", "robots", "panda_description", "urdf",
                        "panda_collision.urdf")


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class PandaModel:
    """An immutable Panda: Pinocchio ``model``, capsule ``capsules`` and mesh ``meshes`` geometry models.

    Not thread-safe: ``ee_position_m`` uses one scratch ``pin.Data``; make your own with
    ``model.createData()`` for anything concurrent. Limits are per joint (7,), SI units.
    """

    model: object  # pin.Model (7 arm joints, fingers locked, base pose applied)
    capsules: object  # pin.GeometryModel: 13 coal.Capsule objects
    capsule_links: tuple[str, ...]  # link (frame) name of each capsule, same order as capsules
    base_position_m: tuple[float, float, float]
    base_rpy_deg: tuple[float, float, float]
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    q_ready: np.ndarray
    ee_frame_id: int
    _data: object
    finger_opening_m: float = 0.04
    limit_fraction: float = 1.0  # v_max, a_max and j_max are this fraction of the Panda's limits (`derated`)
    _lazy: dict = field(default_factory=dict, repr=False)  # the visual meshes, once loaded

    @property
    def nq(self) -> int:
        return 7

    @property
    def meshes(self):
        """pin.GeometryModel of the visual meshes (BVH), for comparison/benchmarks only. Loaded on first use:
        reading the mesh files takes 0.5-0.9 s, which no run needs (the monitor uses the capsules)."""
        if "meshes" not in self._lazy:
            self._lazy["meshes"] = _visual_meshes(self.base_position_m, self.base_rpy_deg, self.finger_opening_m)
        return self._lazy["meshes"]

    def ee_position_m(self, q_rad) -> np.ndarray:
        """World position (3,) in m of the hand TCP frame (``panda_hand_tcp``) at joint angles q (7,) rad."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self._data, np.asarray(q_rad, dtype=float))
        return self._data.oMf[self.ee_frame_id].translation.copy()

    def frame_position_m(self, q_rad, frame: str) -> np.ndarray:
        """World position (3,) in m of any named frame (e.g. ``panda_link4``) at q (7,) rad."""
        import pinocchio as pin

        if not self.model.existFrame(frame):
            raise RobotBridgeError(f"unknown Panda frame {frame!r}")
        pin.framesForwardKinematics(self.model, self._data, np.asarray(q_rad, dtype=float))
        return self._data.oMf[self.model.getFrameId(frame)].translation.copy()

    def within_limits(self, q_rad, tol_rad: float = 1e-6) -> bool:
        q = np.asarray(q_rad, dtype=float)
        return bool(q.shape == (7,) and np.all(q >= self.q_min - tol_rad) and np.all(q <= self.q_max + tol_rad))


def base_placement(base_position_m, base_rpy_deg):
    """SE3 world <- panda_link0 from a position (m) and roll/pitch/yaw (degrees, R = Rz(yaw) Ry(pitch) Rx(roll))."""
    import pinocchio as pin

    rpy = np.radians(np.asarray(base_rpy_deg, dtype=float))
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(base_position_m, dtype=float))


def urdf_cylinders(urdf_path: str) -> list[tuple[str, float, float]]:
    """(link name, radius m, full length m) of every collision cylinder in the URDF, in file order."""
    out = []
    for link in ET.parse(urdf_path).getroot().iter("link"):
        for col in link.iter("collision"):
            cyl = col.find("geometry/cylinder")
            if cyl is not None:
                out.append((link.get("name"), float(cyl.get("radius")), float(cyl.get("length"))))
    return out


def load_panda(base_position_m=(0.0, 0.0, 0.0), base_rpy_deg=(0.0, 0.0, 0.0),
               finger_opening_m: float = 0.04) -> PandaModel:
    """The Panda with its base at ``base_position_m`` (m) / ``base_rpy_deg`` (deg) in the world. Cached per pose."""
    key = (tuple(float(x) for x in base_position_m), tuple(float(x) for x in base_rpy_deg), float(finger_opening_m))
    if len(key[0]) != 3 or len(key[1]) != 3 or not all(np.isfinite(key[0] + key[1])):
        raise RobotBridgeError(f"robot base pose needs 3 finite numbers each, got {base_position_m}, {base_rpy_deg}")
    return _load(*key)


def derated(panda: PandaModel, limit_fraction: float) -> PandaModel:
    """``panda`` with its joint velocity, acceleration and jerk limits scaled by ``limit_fraction`` in (0, 1]
    (1 returns it unchanged). Everything planned from the model (the nominal cycle, the speed scale's ramp,
    the stop the monitor assumes and the player plays) then stays within the lower limits, and the
    simulated Panda refuses what exceeds them."""
    f = float(limit_fraction)
    if not 0.0 < f <= 1.0:
        raise RobotBridgeError(f"limit_fraction must be in (0, 1], got {limit_fraction!r}")
    if f == 1.0:
        return panda
    return replace(panda, v_max=_ro(panda.v_max * f), a_max=_ro(panda.a_max * f), j_max=_ro(panda.j_max * f),
                   limit_fraction=panda.limit_fraction * f, _data=panda.model.createData(), _lazy={})


def _reduced(geometry_type, finger_opening_m: float):
    """(the 7-joint model, its geometry of `geometry_type`): the URDF's model with the fingers locked at
    `finger_opening_m` (m), before the base pose is applied."""
    import pinocchio as pin

    urdf = collision_urdf_path()
    full = pin.buildModelFromUrdf(urdf)
    geometry = pin.buildGeomFromUrdf(full, urdf, geometry_type, package_dirs=[share_dir()])
    q_ref = pin.neutral(full)
    lock = []
    for name in FINGER_JOINTS:
        jid = full.getJointId(name)
        q_ref[full.joints[jid].idx_q] = finger_opening_m
        lock.append(jid)
    model, (reduced,) = pin.buildReducedModel(full, [geometry], lock, q_ref)
    if model.nq != 7:
        raise RobotBridgeError(f"expected a 7-joint Panda after locking the fingers, got nq={model.nq}")
    return model, reduced


def _place_geometry(g_model, base) -> None:
    """Everything attached to the universe joint moves with the base (SE3 `base`)."""
    for g in g_model.geometryObjects:
        if g.parentJoint == 0:
            g.placement = base * g.placement


@functools.lru_cache(maxsize=8)
def _visual_meshes(base_position_m, base_rpy_deg, finger_opening_m):
    import pinocchio as pin

    _model, vis = _reduced(pin.GeometryType.VISUAL, finger_opening_m)
    _place_geometry(vis, base_placement(base_position_m, base_rpy_deg))
    return vis


@functools.lru_cache(maxsize=8)
def _load(base_position_m, base_rpy_deg, finger_opening_m) -> PandaModel:
    import coal
    import pinocchio as pin

    model, col = _reduced(pin.GeometryType.COLLISION, finger_opening_m)

    # Bake the base pose in: everything attached to the universe joint moves with the base.
    base = base_placement(base_position_m, base_rpy_deg)
    for jid in range(1, model.njoints):
        if model.parents[jid] == 0:
            model.jointPlacements[jid] = base * model.jointPlacements[jid]
    for f in model.frames:
        if f.parentJoint == 0 and f.name != "universe":
            f.placement = base * f.placement
    _place_geometry(col, base)

    capsules = pin.GeometryModel()
    links = []
    for g in col.geometryObjects:
        if not isinstance(g.geometry, coal.Cylinder):
            continue  # the end spheres are part of the capsule
        r, hl = float(g.geometry.radius), float(g.geometry.halfLength)
        cap = pin.GeometryObject(g.name + "_capsule", g.parentJoint, g.parentFrame,
                                 g.placement, coal.Capsule(r, 2.0 * hl))  # full length, not hl
        capsules.addGeometryObject(cap)
        links.append(model.frames[g.parentFrame].name)
    if len(links) != 13:
        raise RobotBridgeError(f"expected 13 collision capsules in {collision_urdf_path()}, found {len(links)}")

    lo = _ro(model.lowerPositionLimit)
    hi = _ro(model.upperPositionLimit)
    return PandaModel(
        model=model, capsules=capsules, capsule_links=tuple(links),
        base_position_m=base_position_m, base_rpy_deg=base_rpy_deg,
        q_min=lo, q_max=hi, v_max=_ro(V_MAX_RADPS), a_max=_ro(A_MAX_RADPS2), j_max=_ro(J_MAX_RADPS3),
        q_ready=_ro(Q_READY_RAD), ee_frame_id=int(model.getFrameId(EE_FRAME)), _data=model.createData(),
        finger_opening_m=finger_opening_m,
    )
