"""Foxglove display topics: the cell as a 3D scene (`foxglove.SceneUpdate` on `/viz/scene`) and frames
(`foxglove.FrameTransform` on `/viz/tf`), JSON-encoded.

The schemas are in `foxglove_schemas`. Entities (frame `world`):

    room      box edges (LINE_LIST)                       anchors   a sphere and a label per anchor
    hand      the estimate with its uncertainty ellipsoid (k-sigma of the monitor's Z_d, 99.9 % in 3D)
    truth     the simulator's true tag position (simulation only)
    robot     the 13 Panda capsules (cylinder + two spheres each) at the current joint state
    zone      protective zone: a translucent sphere of radius S_p + hand radius around the hand;
              green at full speed, amber while scaled, red when stopped
    status    a text line: scale, reason, hand status

The speed scale itself is plot-able as `/safety/scale.scale`.
"""
from __future__ import annotations

import math

import numpy as np

from hrc_localizer.runtime import topics as T

# --- builders ----------------------------------------------------------------------------------------------
def stamp(t_ns: int) -> dict:
    t = max(int(t_ns), 0)
    return {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}


def v3(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


IDENTITY_Q = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def quat_from_matrix(R) -> dict:
    """Unit quaternion (x, y, z, w) of a proper rotation matrix (Shepperd's method, no scipy per call)."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(R, dtype=float).tolist()
    tr = a + e + i
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (h - f) / s, (c - g) / s, (d - b) / s
    elif a > e and a > i:
        s = 2.0 * math.sqrt(1.0 + a - e - i)
        w, x, y, z = (h - f) / s, 0.25 * s, (b + d) / s, (c + g) / s
    elif e > i:
        s = 2.0 * math.sqrt(1.0 + e - a - i)
        w, x, y, z = (c - g) / s, (b + d) / s, 0.25 * s, (f + h) / s
    else:
        s = 2.0 * math.sqrt(1.0 + i - a - e)
        w, x, y, z = (d - b) / s, (c + g) / s, (f + h) / s, 0.25 * s
    return {"x": x, "y": y, "z": z, "w": w}


def pose(p, q: dict = IDENTITY_Q) -> dict:
    return {"position": v3(p), "orientation": q}


def rgba(r, g, b, a=1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def entity(t_ns: int, eid: str, **prims) -> dict:
    e = {"timestamp": stamp(t_ns), "frame_id": "world", "id": eid, "lifetime": {"sec": 0, "nsec": 0},
         "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
         "lines": [], "triangles": [], "texts": [], "models": []}
    e.update(prims)
    return e


def ellipsoid(p, cov: np.ndarray, k: float, color: dict) -> dict | None:
    """A sphere primitive shaped as the k-sigma ellipsoid of `cov` (m^2) at `p` (m); None if not finite."""
    cov = np.asarray(cov, dtype=float)
    if not (np.isfinite(cov).all() and np.isfinite(p).all()):
        return None
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    if np.linalg.det(vec) < 0:
        vec[:, 0] = -vec[:, 0]
    size = 2.0 * k * np.sqrt(np.clip(lam, 1e-12, 1e4))
    return {"pose": pose(p, quat_from_matrix(vec)), "size": v3(size), "color": color}


def room_lines(lo, hi) -> list[dict]:
    c = [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    edges = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
    pts = [v3(c[i]) for e in edges for i in e]
    return [{"type": 2, "pose": pose((0, 0, 0)), "thickness": 0.01, "scale_invariant": False, "points": pts,
             "color": rgba(0.6, 0.6, 0.6, 1.0), "colors": [], "indices": []}]


class SceneBuilder:
    """Publishes `/viz/scene` and `/viz/tf` through `write(topic, log_time, publish_time, msg)`."""

    def __init__(self, cell, panda, write, static_every: int = 10) -> None:
        import pinocchio as pin

        self.cell, self.panda, self.write = cell, panda, write
        self.static_every = static_every
        self._n = 0
        self._pin = pin
        self._data = panda.model.createData()
        self._gdata = pin.GeometryData(panda.capsules)
        self._caps = [(g.geometry.radius, g.geometry.halfLength) for g in panda.capsules.geometryObjects]
        self.room = self._room()
        self.anchors = [(a.id, np.asarray(a.position_m)) for a in cell.anchors]
        from hrc_localizer.cell import RobotConfig
        robot = cell.robot or RobotConfig()
        self.base_p, self.base_rpy = robot.base_position_m, robot.base_rpy_deg
        from scipy.spatial.transform import Rotation
        self.base_q = quat_from_matrix(Rotation.from_euler("xyz", self.base_rpy, degrees=True).as_matrix())

    def _room(self):
        try:
            from hrc_localizer.scenario_bridge import to_cell_spec
            lo, hi = to_cell_spec(self.cell).room_box()
        except Exception:  # noqa: BLE001 - the simulator is optional for display: fall back to the anchors
            p = self.cell.positions_m()
            lo, hi = p.min(axis=0) - 0.5, p.max(axis=0) + 0.5
            lo[2] = 0.0
        return np.asarray(lo, float), np.asarray(hi, float)

    def _static(self, t_ns: int) -> list[dict]:
        anchors = entity(t_ns, "anchors",
                         spheres=[{"pose": pose(p), "size": v3((0.12, 0.12, 0.12)), "color": rgba(0.2, 0.4, 1.0)}
                                  for _, p in self.anchors],
                         texts=[{"pose": pose(p + np.array([0, 0, 0.15])), "billboard": True, "font_size": 14.0,
                                 "scale_invariant": True, "color": rgba(1, 1, 1), "text": aid} for aid, p in self.anchors])
        return [entity(t_ns, "room", lines=room_lines(*self.room)), anchors]

    def _robot(self, t_ns: int, q) -> dict:
        pin = self._pin
        pin.updateGeometryPlacements(self.panda.model, self._data, self.panda.capsules, self._gdata, np.asarray(q))
        cyl, sph = [], []
        col = rgba(0.9, 0.9, 0.95, 0.9)
        for (r, hl), M in zip(self._caps, self._gdata.oMg):
            R, c = M.rotation, M.translation
            qd = quat_from_matrix(R)
            cyl.append({"pose": pose(c, qd), "size": v3((2 * r, 2 * r, 2 * hl)), "bottom_scale": 1.0, "top_scale": 1.0,
                        "color": col})
            for sgn in (-1.0, 1.0):
                sph.append({"pose": pose(c + sgn * hl * R[:, 2]), "size": v3((2 * r,) * 3), "color": col})
        return entity(t_ns, "robot", cylinders=cyl, spheres=sph)

    def publish(self, t_ns: int, loc, mon, js) -> None:
        ents = self._static(t_ns) if self._n % self.static_every == 0 else []
        self._n += 1
        hand, est = loc.hand, loc.estimate
        dec, sep = mon.decision, mon.separation
        k = mon.monitor.ssm.z_d_k
        p = np.asarray(hand.p_m)
        e = ellipsoid(p, hand.cov_m2, k, rgba(1.0, 0.55, 0.1, 0.35))
        ents.append(entity(t_ns, "hand", spheres=[s for s in (
            e, {"pose": pose(p), "size": v3((0.04, 0.04, 0.04)), "color": rgba(1.0, 0.5, 0.0)}) if s is not None]))
        ents.append(self._robot(t_ns, js.q_rad))
        sp = sep.protective_distance_m if sep is not None else math.nan
        if math.isfinite(sp):
            s = dec.scale
            color = rgba(0.1, 0.8, 0.2, 0.12) if s >= 1.0 else rgba(1.0, 0.7, 0.0, 0.15) if s > 0 else rgba(1.0, 0.1, 0.1, 0.18)
            d = 2.0 * (sp + mon.monitor.params.hand_radius_m)
            ents.append(entity(t_ns, "zone", spheres=[{"pose": pose(p), "size": v3((d, d, d)), "color": color}]))
        else:
            ents.append(entity(t_ns, "zone"))
        text = f"scale {dec.scale:.2f} ({dec.reason}), hand {hand.status}, {est.method}"
        ents.append(entity(t_ns, "status", texts=[{"pose": pose(p + np.array([0, 0, 0.35])), "billboard": True,
                                                   "font_size": 14.0, "scale_invariant": True, "color": rgba(1, 1, 1),
                                                   "text": text}]))
        self.write(T.SCENE, t_ns, t_ns, {"deletions": [], "entities": ents})
        self.write(T.TF, t_ns, t_ns, {"timestamp": stamp(t_ns), "parent_frame_id": "world",
                                      "child_frame_id": "panda_link0", "translation": v3(self.base_p),
                                      "rotation": self.base_q})
        if np.isfinite(p).all():
            self.write(T.TF, t_ns, t_ns, {"timestamp": stamp(t_ns), "parent_frame_id": "world", "child_frame_id": "hand",
                                          "translation": v3(p), "rotation": IDENTITY_Q})
