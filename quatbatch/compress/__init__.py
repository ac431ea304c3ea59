"""Animation compression with an object-space error bound (ACL's shell metric).

:func:`shell_error` measures how far virtual vertices at a shell distance from
every joint move between two animations, through the hierarchy;
:func:`compress` chooses the keys of every channel so that this error stays
under a precision, stores them compactly and checks the bound on the file it
wrote.
"""

from ..skeleton import Pose, Skeleton, local_pose
from .api import compress
from .error import ShellError, ShellEvaluator, shell_error, world_transforms

__all__ = [
    "Pose",
    "ShellError",
    "ShellEvaluator",
    "Skeleton",
    "compress",
    "local_pose",
    "shell_error",
    "world_transforms",
]
