"""The shell metric's loop: how far virtual skin vertices move between two poses.

Each joint carries three vertices at the shell distance ``d`` along its local
axes; given both poses' object-space 3x4 affines (:func:`.kinematics.world_transforms`),
:func:`shell_errors` measures, per frame and joint, the largest of the three
vertex displacements (``quatbatch.compress.ShellEvaluator.errors``). A loop
over frames, in threads on blocks of frames for a large animation.
"""

from __future__ import annotations

from math import sqrt

from .._jit import row_twins


@row_twins(split=(0, 1, 3), count=3, scale=2)  # row blocks of frames: a, b and out
def shell_errors(a, b, d, out):
    """``out[f, j]``: the largest of the three vertex displacements between ``a`` and ``b``.

    ``a`` and ``b`` ``(F, J, 12)`` float64, row-major 3x4 affines; the vertex on
    axis ``k`` is ``d`` times column ``k`` plus the translation.
    """
    nf = a.shape[0]
    nj = a.shape[1]
    for f in range(nf):
        for j in range(nj):
            worst = 0.0
            for k in range(3):  # the vertex on axis k: d * column k + translation
                e2 = 0.0
                for row in range(3):
                    e = d * (a[f, j, 4 * row + k] - b[f, j, 4 * row + k]) + (
                        a[f, j, 4 * row + 3] - b[f, j, 4 * row + 3]
                    )
                    e2 += e * e
                worst = max(worst, sqrt(e2))
            out[f, j] = worst
