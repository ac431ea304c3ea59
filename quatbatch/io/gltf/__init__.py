"""glTF 2.0 animations: keyframe channels in, keyframe channels out.

:func:`load_animations` reads the animations of a ``.gltf`` (external ``.bin``
files or embedded ``data:`` URIs) or ``.glb`` file into :class:`Animation`
objects whose :class:`Channel` s hold NumPy arrays. Rotations come out **scalar
first** ``(w, x, y, z)``, converted from glTF's ``(x, y, z, w)``, exactly as
stored: a stored quaternion of norm 0.99985 stays so (the samplers normalize).
:func:`save_animations` writes a copy of a file whose animations are replaced,
in the same or the other container; :func:`save_scene` writes a new scene;
:func:`load_nodes` reads the node hierarchy.

Reading validates the JSON strictly and decodes accessors with NumPy (float,
normalized integer, sparse, strided); it needs nothing beyond NumPy, except
for bufferViews compressed with EXT_meshopt_compression or
KHR_meshopt_compression, decoded by the ``meshopt`` package (the ``[meshopt]``
extra). A malformed file is a ``ValueError`` that names the file and the
problem; so is one that requires an extension quatbatch cannot decode.
Writing needs pygltflib (the ``[gltf]`` extra), and ``meshopt`` to compress.

The layers, from the bottom: :mod:`.compression` (the meshopt codec),
:mod:`.container` (JSON, GLB chunks, buffers, accessors), :mod:`.model`
(channels, animations, nodes), :mod:`.read`, :mod:`.pack` (byte layout per
container), :mod:`.layout` (the new animations' accessors and bytes, for every
writer), :mod:`.write`, :mod:`.scene`.
"""

from .model import Animation, Channel, Node
from .read import load_animations, load_nodes
from .scene import save_scene
from .write import save_animations

__all__ = [
    "Animation",
    "Channel",
    "Node",
    "load_animations",
    "load_nodes",
    "save_animations",
    "save_scene",
]
