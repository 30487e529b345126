"""JSON Schemas of the Foxglove display messages (`foxglove.SceneUpdate`, `foxglove.FrameTransform`),
following the published Foxglove JSON schemas' field layout (names, nesting, `time` as {sec, nsec}):
Foxglove recognises them by schema name."""
from __future__ import annotations

_NUM = {"type": "number"}
_VEC3 = {"title": "foxglove.Vector3", "type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM},
         "required": ["x", "y", "z"]}
_QUAT = {"title": "foxglove.Quaternion", "type": "object",
         "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}, "required": ["x", "y", "z", "w"]}
_POSE = {"title": "foxglove.Pose", "type": "object", "properties": {"position": _VEC3, "orientation": _QUAT},
         "required": ["position", "orientation"]}
_COLOR = {"title": "foxglove.Color", "type": "object",
          "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}, "required": ["r", "g", "b", "a"]}
_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                          "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_DURATION = {"type": "object", "title": "duration", "properties": {"sec": {"type": "integer"},
                                                                  "nsec": {"type": "integer", "minimum": 0}}}


def _prim(title: str, props: dict) -> dict:
    return {"type": "array", "items": {"title": title, "type": "object", "properties": props}}


_ENTITY = {
    "title": "foxglove.SceneEntity", "type": "object",
    "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": {"type": "object", "properties": {"key": {"type": "string"},
                                                                                 "value": {"type": "string"}}}},
        "arrows": _prim("foxglove.ArrowPrimitive", {"pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM,
                                                    "head_length": _NUM, "head_diameter": _NUM, "color": _COLOR}),
        "cubes": _prim("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
        "spheres": _prim("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
        "cylinders": _prim("foxglove.CylinderPrimitive", {"pose": _POSE, "size": _VEC3, "bottom_scale": _NUM,
                                                          "top_scale": _NUM, "color": _COLOR}),
        "lines": _prim("foxglove.LinePrimitive", {
            "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
            "pose": _POSE, "thickness": _NUM, "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": _VEC3}, "color": _COLOR,
            "colors": {"type": "array", "items": _COLOR}, "indices": {"type": "array", "items": {"type": "integer"}}}),
        "triangles": _prim("foxglove.TriangleListPrimitive", {"pose": _POSE, "points": {"type": "array", "items": _VEC3},
                                                              "color": _COLOR}),
        "texts": _prim("foxglove.TextPrimitive", {"pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM,
                                                  "scale_invariant": {"type": "boolean"}, "color": _COLOR,
                                                  "text": {"type": "string"}}),
        "models": _prim("foxglove.ModelPrimitive", {"pose": _POSE, "scale": _VEC3, "color": _COLOR,
                                                    "override_color": {"type": "boolean"}, "url": {"type": "string"},
                                                    "media_type": {"type": "string"}, "data": {"type": "string"}}),
    },
}
SCENE_SCHEMA = {"title": "foxglove.SceneUpdate", "description": "An update to the entities displayed in a 3D scene",
                "type": "object", "properties": {
                    "deletions": {"type": "array", "items": {"title": "foxglove.SceneEntityDeletion", "type": "object",
                                                             "properties": {"timestamp": _TIME, "type": {"type": "integer"},
                                                                            "id": {"type": "string"}}}},
                    "entities": {"type": "array", "items": _ENTITY}}}
TF_SCHEMA = {"title": "foxglove.FrameTransform", "description": "A transform between two reference frames in 3D space",
             "type": "object", "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                                              "child_frame_id": {"type": "string"}, "translation": _VEC3,
                                              "rotation": _QUAT}}
