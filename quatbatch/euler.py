"""Euler angles: from_euler / to_euler, all 12 sequences, intrinsic and extrinsic."""
# STUB: being written; every function raises until then.

__all__ = ["from_euler", "to_euler"]


def _stub(*args, **kwargs):
    raise NotImplementedError


from_euler = to_euler = _stub
