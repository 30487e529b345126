"""Hand-to-robot separation: minimum distance between a hand sphere and the robot geometry.

One ``SeparationQuery`` owns a private copy of the geometry model (capsules by default, meshes for
comparison), a hand sphere attached to the world and one collision pair per robot object, plus scratch
Pinocchio data. ``compute`` runs kinematics + Jacobians once and returns the closest pair with witness
points and the "approach row" g (1x7): g @ dq is the velocity (m/s) of the robot's witness point along the
unit direction from robot to hand, for any joint velocity dq. Not thread-safe (scratch data).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import RobotBridgeError
from .panda_model import PandaModel
from .records import frozen


@dataclass(frozen=True)
class PayloadCapsule:
    """A carried object as a capsule along the hand z axis: radius_m, full length_m, centre in the hand frame."""

    radius_m: float
    length_m: float
    center_in_hand_m: tuple[float, float, float] = (0.0, 0.0, 0.1)


class Closest(NamedTuple):
    """Closest robot/hand pair. distance_m < 0 means penetration. approach_row: (7,) see module doc. (A
    NamedTuple: one is made every millisecond.)"""

    distance_m: float
    witness_robot_m: np.ndarray
    witness_hand_m: np.ndarray
    normal: np.ndarray  # unit, robot -> hand
    link: str
    approach_row: np.ndarray


class SeparationQuery:
    """Distances from a hand sphere (radius ``hand_radius_m``) to the robot's ``geometry`` ("capsules"/"meshes")."""

    def __init__(self, panda: PandaModel, hand_radius_m: float = 0.05, geometry: str = "capsules",
                 payload: PayloadCapsule | None = None):
        import coal
        import pinocchio as pin

        if geometry not in ("capsules", "meshes"):
            raise RobotBridgeError(f"geometry must be 'capsules' or 'meshes', got {geometry!r}")
        if not hand_radius_m >= 0.0:
            raise RobotBridgeError(f"hand_radius_m must be >= 0, got {hand_radius_m}")
        self._pin = pin
        self.panda = panda
        model = panda.model
        gm = (panda.capsules if geometry == "capsules" else panda.meshes).copy()
        if payload is not None:
            hand_frame = model.getFrameId("panda_hand")
            f = model.frames[hand_frame]
            placement = f.placement * pin.SE3(np.eye(3), np.asarray(payload.center_in_hand_m, dtype=float))
            gm.addGeometryObject(pin.GeometryObject("payload_capsule", f.parentJoint, hand_frame, placement,
                                                    coal.Capsule(payload.radius_m, payload.length_m)))
        n_robot = len(gm.geometryObjects)
        self._links = tuple(
            "payload" if g.name == "payload_capsule" else model.frames[g.parentFrame].name
            for g in gm.geometryObjects)
        self._joints = tuple(int(g.parentJoint) for g in gm.geometryObjects)
        self.object_joints = self._joints[:n_robot]  # the joint (0 = the base) each robot object moves with
        # radius 0 is legal in coal but a point has no interior; keep a tiny sphere for a stable normal.
        self._hand = gm.addGeometryObject(pin.GeometryObject("hand", 0, 0, pin.SE3.Identity(),
                                                             coal.Sphere(max(hand_radius_m, 1e-6))))
        for i in range(n_robot):
            gm.addCollisionPair(pin.CollisionPair(i, self._hand))
        self._gm = gm
        self._gd = pin.GeometryData(gm)
        self._data = model.createData()
        # references into the scratch data, kept rather than looked up every millisecond
        self._hand_placement = self._gd.oMg[self._hand]
        self._results = [self._gd.distanceResults[k] for k in range(len(gm.collisionPairs))]
        self._oMi = [self._data.oMi[j] for j in range(model.njoints)]
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.n_objects = n_robot
        # The last query: an arm at rest keeps q, and the hand observation changes at 20 Hz, so half of a
        # near-field run's 1 kHz queries repeat the last one exactly (the kinematics repeat more often).
        self._kinematics_of: bytes | None = None  # q (bytes) the scratch data's kinematics are for
        self._distances_of: bytes | None = None  # hand centre (bytes) the distances are for, at that q
        self._closest_object = -1  # the object closest at those inputs
        self._closest: Closest | None = None  # its pair, once `compute` built it

    def compute(self, q_rad: np.ndarray, hand_p_m: np.ndarray) -> Closest:
        """Closest pair at joint angles q (7,) rad and hand centre hand_p_m (3,) m, float arrays. Inputs must
        be finite. The same inputs as the last call give the same answer (the same object: read-only arrays)."""
        k = self._update(q_rad, hand_p_m)
        if self._closest is None:
            self._closest = self._closest_of(k)  # (pair k is robot object k)
        return self._closest

    def distance_m(self, q_rad: np.ndarray, hand_p_m: np.ndarray) -> float:
        """`compute(q_rad, hand_p_m).distance_m` without building the pair's witnesses and approach row (the
        Python around them costs three times the kinematics and distances)."""
        return float(self._results[self._update(q_rad, hand_p_m)].min_distance)

    def _update(self, q_rad: np.ndarray, hand_p_m: np.ndarray) -> int:
        """Kinematics at q and every pair's distance to the hand at hand_p_m, each only if its inputs changed
        since the last call; returns the closest object."""
        pin = self._pin
        q_key, hand_key = np.asarray(q_rad, dtype=float).tobytes(), np.asarray(hand_p_m, dtype=float).tobytes()
        if q_key != self._kinematics_of:
            # (a failing call leaves no stale kinematics or distances behind)
            self._kinematics_of, self._distances_of, self._closest = None, None, None
            pin.computeJointJacobians(self.panda.model, self._data, q_rad)  # also the forward kinematics (oMi)
            pin.updateGeometryPlacements(self.panda.model, self._data, self._gm, self._gd)
            self._kinematics_of = q_key
        if hand_key != self._distances_of:
            self._distances_of, self._closest = None, None
            self._hand_placement.translation = hand_p_m
            self._closest_object = pin.computeDistances(self._gm, self._gd)
            self._distances_of = hand_key
        return self._closest_object

    def _closest_of(self, i: int) -> Closest:
        """Robot object i's pair at the current distances (pair k is robot object k: added in that order)."""
        res = self._results[i]
        p_robot = np.array(res.getNearestPoint1())
        p_hand = np.array(res.getNearestPoint2())
        n = np.array(res.normal)  # coal: from object 1 (robot) to object 2 (hand)
        row = self._approach_row(i, p_robot, n)
        # fresh arrays handed over read-only, so the SeparationResult built from them shares them
        return Closest(float(res.min_distance), frozen(p_robot), frozen(p_hand), frozen(n), self._links[i],
                       frozen(row))

    def _approach_row(self, i: int, p_robot: np.ndarray, n: np.ndarray, jacobian: np.ndarray | None = None) -> np.ndarray:
        """(7,) approach row of robot object i with witness point p_robot and unit normal n (robot -> hand) at
        the current kinematics; `jacobian`: its joint's Jacobian (LOCAL_WORLD_ALIGNED) if already fetched."""
        jid = self._joints[i]
        if jid == 0:
            return np.zeros(7)  # the base does not move
        J = self._pin.getJointJacobian(self.panda.model, self._data, jid, self._lwa) if jacobian is None else jacobian
        # v_point = J_lin dq + (J_ang dq) x r  =>  n . v_point = (n J_lin + (r x n) J_ang) dq, with r from the
        # joint origin to the witness point (written out in floats: this runs every millisecond)
        rx, ry, rz = (p_robot - self._oMi[jid].translation).tolist()
        nx, ny, nz = n.tolist()
        return np.array((nx, ny, nz, ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx)).dot(J)

    def near(self, band_m: float) -> list[Closest]:
        """The robot objects other than the closest within `band_m` of its distance, at the inputs of the
        last `compute`, each as a `Closest` (nearest first)."""
        return sorted((self._closest_of(i) for i in self.candidates(band_m)[0]), key=lambda x: x.distance_m)

    def candidates(self, band_m: float) -> tuple[list[int], np.ndarray, np.ndarray]:
        """(object indices, their distances (m,) m, their unit normals robot -> hand (m, 3)) of the robot
        objects other than the closest within `band_m` of its distance, at the inputs of the last `compute`
        (no witnesses or approach rows: `pair_of` builds one's pair)."""
        if self._closest is None:
            return [], np.zeros(0), np.zeros((0, 3))
        limit = self._closest.distance_m + band_m
        near = [(i, res) for i, res in enumerate(self._results)
                if i != self._closest_object and res.min_distance <= limit]
        return ([i for i, _ in near], np.array([res.min_distance for _, res in near]),
                np.array([res.normal for _, res in near]).reshape(-1, 3))

    def pair_of(self, i: int) -> Closest:
        """Robot object i's pair at the inputs of the last `compute`."""
        return self._closest_of(i)

    def robot_objects(self) -> list:
        """The robot's geometry objects (Pinocchio `GeometryObject`, placement relative to the parent joint),
        in object order."""
        return list(self._gm.geometryObjects)[: self.n_objects]

    def distances(self, q_rad: np.ndarray, hand_p_m: np.ndarray) -> tuple[np.ndarray, int]:
        """Every robot object's distance (n,) m to the hand at (q, hand) (the inputs of `compute`), and the
        index of the one `compute` calls closest. A part farther away than the closest may approach faster:
        S_p holds for the robot only if it holds for each part (`approach_rows`)."""
        k = self._update(q_rad, hand_p_m)  # kinematics, Jacobians and every pair's distance at these inputs
        # (pair k is robot object k: the pairs were added in that order)
        return np.array([res.min_distance for res in self._results]), k

    def approach_rows(self, objects: np.ndarray) -> np.ndarray:
        """(len(objects), 7) approach rows of those robot objects at the inputs of the last `distances` call:
        row @ dq is the speed (m/s) of the object's witness point toward the hand."""
        pin, model, data = self._pin, self.panda.model, self._data
        jacobians = {j: pin.getJointJacobian(model, data, j, self._lwa) for j in {self._joints[i] for i in objects} if j}
        return np.array([self._approach_row(i, np.array(self._results[i].getNearestPoint1()),
                                            np.array(self._results[i].normal), jacobians.get(self._joints[i]))
                         for i in objects]).reshape(len(objects), 7)
