"""quatbatch: batch quaternion math on NumPy arrays, in Numba kernels.

Quaternions are the last axis of a float32/float64 array, scalar first
``(w, x, y, z)``; every function broadcasts over leading axes. Importing the
package compiles nothing: each kernel is compiled (or loaded from the on-disk
cache) on its first call.
"""

from .algebra import (
    canonicalize,
    conjugate,
    identity,
    inverse,
    multiply,
    norm,
    normalize,
    random,
    rotate,
)
from .convert import (
    from_axis_angle,
    from_matrix,
    from_rotvec,
    from_scipy,
    from_xyzw,
    to_axis_angle,
    to_matrix,
    to_rotvec,
    to_scipy,
    to_xyzw,
)
from .euler import from_euler, to_euler
from .interp import angle_between, cumprod, mean, nlerp, power, slerp, unflip
from .kinematics import (
    angular_velocity,
    forward_kinematics,
    integrate_angular_velocity,
    unwrap_euler,
)
from .reduction import reduce_keys
from .tracks import resample, sample, sample_tracks

__version__ = "0.1.0"

__all__ = [
    "angle_between",
    "angular_velocity",
    "canonicalize",
    "conjugate",
    "cumprod",
    "forward_kinematics",
    "from_axis_angle",
    "from_euler",
    "from_matrix",
    "from_rotvec",
    "from_scipy",
    "from_xyzw",
    "identity",
    "integrate_angular_velocity",
    "inverse",
    "mean",
    "multiply",
    "nlerp",
    "norm",
    "normalize",
    "power",
    "random",
    "reduce_keys",
    "resample",
    "rotate",
    "sample",
    "sample_tracks",
    "slerp",
    "to_axis_angle",
    "to_euler",
    "to_matrix",
    "to_rotvec",
    "to_scipy",
    "to_xyzw",
    "unflip",
    "unwrap_euler",
]
