"""Interpolation and sequences: slerp, nlerp, power, angle_between, cumprod, unflip, mean."""
# STUB: being written; every function raises until then.

__all__ = ["slerp", "nlerp", "power", "angle_between", "cumprod", "unflip", "mean"]


def _stub(*args, **kwargs):
    raise NotImplementedError


slerp = nlerp = power = angle_between = cumprod = unflip = mean = _stub
