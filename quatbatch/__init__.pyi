"""The public functions of quatbatch: each declared once, here, by the line that imports it.

Type checkers and editors read this stub in place of ``__init__.py`` (every
name with its signature, through its home module); at run time
``__init__.py`` reads the same lines, without importing anything, for
``__all__`` and the lazy look-up (scientific-python SPEC 1). A new public
function is one line here, ``from .<home> import <name> as <name>`` (the
``as`` form is what makes a stub re-export a name); ``tests/test_import.py``,
``tests/test_dask.py`` and ``quatbatch compile`` go over every name declared.
"""

from .algebra import canonicalize as canonicalize
from .algebra import conjugate as conjugate
from .algebra import identity as identity
from .algebra import inverse as inverse
from .algebra import multiply as multiply
from .algebra import norm as norm
from .algebra import normalize as normalize
from .algebra import random as random
from .algebra import rotate as rotate
from .convert import from_axis_angle as from_axis_angle
from .convert import from_matrix as from_matrix
from .convert import from_rotvec as from_rotvec
from .convert import from_scipy as from_scipy
from .convert import from_xyzw as from_xyzw
from .convert import to_axis_angle as to_axis_angle
from .convert import to_matrix as to_matrix
from .convert import to_rotvec as to_rotvec
from .convert import to_scipy as to_scipy
from .convert import to_xyzw as to_xyzw
from .euler import from_euler as from_euler
from .euler import to_euler as to_euler
from .fitting import fit_rigid as fit_rigid
from .fitting import fit_rotation as fit_rotation
from .fitting import from_6d as from_6d
from .fitting import from_two_vectors as from_two_vectors
from .fitting import nearest_rotation as nearest_rotation
from .fitting import to_6d as to_6d
from .interp import angle_between as angle_between
from .interp import nlerp as nlerp
from .interp import power as power
from .interp import slerp as slerp
from .kinematics import angular_velocity as angular_velocity
from .kinematics import forward_kinematics as forward_kinematics
from .kinematics import integrate_angular_velocity as integrate_angular_velocity
from .kinematics import unwrap_euler as unwrap_euler
from .reduction import reduce_keys as reduce_keys
from .sequences import cumprod as cumprod
from .sequences import mean as mean
from .sequences import unflip as unflip
from .tracks import resample as resample
from .tracks import sample as sample
from .tracks import sample_tracks as sample_tracks

__version__: str
__all__: list[str]
