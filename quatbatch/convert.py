"""Conversions: rotation matrices, axis-angle, rotation vectors, scalar-last order, scipy."""
# STUB: being written; every function raises until then.

__all__ = ["to_matrix", "from_matrix", "to_axis_angle", "from_axis_angle", "to_rotvec",
           "from_rotvec", "to_xyzw", "from_xyzw", "to_scipy", "from_scipy"]


def _stub(*args, **kwargs):
    raise NotImplementedError


to_matrix = from_matrix = to_axis_angle = from_axis_angle = to_rotvec = from_rotvec = _stub
to_xyzw = from_xyzw = to_scipy = from_scipy = _stub
