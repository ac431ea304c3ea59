"""BVH (Biovision Hierarchy) motion files: :func:`load`, :func:`save`, :class:`Motion`.

No dependency beyond NumPy. A BVH file has a ``HIERARCHY`` (joints, each
with an ``OFFSET`` from its parent and a list of ``CHANNELS``) and a
``MOTION`` block (one row of channel values per frame). This package reads it
into a :class:`Motion` and writes one back, one layer per module:
:mod:`~quatbatch.io.bvh.model` (:class:`Motion`, the channel rules),
:mod:`~quatbatch.io.bvh.parser` (the tokenizer and parser: :func:`load`,
:func:`loads`) and :mod:`~quatbatch.io.bvh.writer` (:func:`save`, :func:`dumps`).

* **Joints** are the ``ROOT`` and ``JOINT`` entries, in the order of the file
  (depth first, so ``parents[j] < j``). ``End Site`` entries are *not*
  joints: they have no channels and no rotation. Their offsets are kept in
  ``end_site_offsets`` (with the joint each hangs from in ``end_site_parents``)
  so that :func:`save` writes them back and :meth:`Motion.end_site_positions`
  can place them.
* **Rotations**: a joint's rotation channels, in the order listed, are the
  *intrinsic* Euler sequence of the same letters, in degrees:
  ``Zrotation Xrotation Yrotation`` is ``"ZXY"``, i.e. ``R = Rz · Rx · Ry``
  (scipy's ``Rotation.from_euler("ZXY", angles, degrees=True)``). Several
  orders may be mixed in one file. A joint with fewer than three rotation
  channels gets the missing axes appended with angle 0 (``Zrotation`` alone is
  ``"ZXY"`` with two zero angles); one with none is ``"XYZ"``, all zero.
* **Positions**: a joint's local translation (in its parent's frame) is its
  ``OFFSET``, except for the components that it has a position channel for,
  which the channel *replaces* per frame (the usual reading for the root, and
  the one used for 6-channel non-root joints too). ``positions`` holds the
  result for every joint, ``root_positions`` that of the first root.
* Global rotations and positions come from :func:`quatbatch.forward_kinematics`:
  ``forward_kinematics(m.rotations, m.parents, offsets=m.positions)``, which
  :meth:`Motion.global_rotations` and :meth:`Motion.global_positions` wrap.

Quaternions are scalar first ``(w, x, y, z)``; every array is float64.

Reading tolerates what real files contain: CRLF or CR line endings, tabs,
mixed rotation orders, 6-channel non-root joints, angles beyond ±360°, a
byte-order mark, Latin-1 names, blank lines, and a header frame count that
disagrees with the rows (a warning names both counts; the rows win).
Malformed files raise :class:`ValueError` naming the file and the line.

Examples
--------
>>> import numpy as np
>>> from quatbatch.io import bvh
>>> text = '''HIERARCHY
... ROOT Hips
... {
...   OFFSET 0 0 0
...   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
...   JOINT Knee
...   {
...     OFFSET 0 -10 0
...     CHANNELS 3 Xrotation Yrotation Zrotation
...     End Site
...     {
...       OFFSET 0 -10 0
...     }
...   }
... }
... MOTION
... Frames: 2
... Frame Time: 0.04
... 1 90 0 90 0 0 0 0 0
... 2 90 0 90 0 0 90 0 0
... '''
>>> m = bvh.loads(text)
>>> m
Motion(2 joints, 2 frames, frame_time=0.04)
>>> m.names, m.orders, m.parents
(['Hips', 'Knee'], ['ZXY', 'XYZ'], array([-1,  0]))
>>> m.root_positions
array([[ 1., 90.,  0.],
       [ 2., 90.,  0.]])
>>> m.global_positions()[1].round(12) + 0.0     # frame 1: hips turned 90° about z
array([[ 2., 90.,  0.],
       [12., 90.,  0.]])
>>> m.end_site_positions()[1].round(12) + 0.0   # the knee bent 90° about x
array([[ 12.,  90., -10.]])
"""

from .model import Motion
from .parser import load, loads
from .writer import dumps, save

__all__ = ["Motion", "dumps", "load", "loads", "save"]
