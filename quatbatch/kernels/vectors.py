"""Per-pair helpers for directions: the minimal rotation between two, a half turn normal to one.

Plain scalars in and out, inlined into their callers (``_jit.inline``), in the
type of their arguments, as :mod:`.scalar`'s helpers.
"""

from __future__ import annotations

from math import sqrt

from .._jit import inline
from . import scalar
from . import vmath as vm


@inline
def half_turn_normal_to(ux, uy, uz):
    """The half turn about ``u × e``, ``e`` the coordinate axis least aligned with ``u``.

    Ties go to the first axis (x, then y).
    """
    ax, ay, az = abs(ux), abs(uy), abs(uz)
    zero = vm.like(ux, 0.0)
    ex = (ax <= ay) & (ax <= az)  # e = x: u × x = (0, uz, -uy)
    ey = ~ex & (ay <= az)  # e = y: u × y = (-uz, 0, ux); else e = z: u × z = (uy, -ux, 0)
    # selects, not branches (the loops that call this vectorize); 0 - 0 is +0: no -0 in the axis
    cx = zero if ex else (zero - uz if ey else uy)
    cy = uz if ex else (zero if ey else zero - ux)
    cz = zero - uy if ex else (ux if ey else zero)
    cx, cy, cz, _ = scalar.unit_vector(cx, cy, cz)
    return zero, cx, cy, cz


@inline
def two_vectors(ux, uy, uz, vx, vy, vz):
    """The smallest rotation taking direction ``u`` to direction ``v`` (unit input), ``w >= 0``.

    ``(1 + u·v, u × v)`` normalized, its ``w`` as ``|u × v|² / (1 - u·v)``
    when ``u·v < 0`` (no cancellation in ``1 + u·v`` near a half turn). For
    exactly opposite directions, the half turn of :func:`half_turn_normal_to`.
    """
    d = ux * vx + uy * vy + uz * vz
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    c2 = cx * cx + cy * cy + cz * cz
    one = vm.like(ux, 1.0)
    w = one + d if d >= vm.like(ux, 0.0) else c2 / (one - d)
    n2 = w * w + c2
    hw, hx, hy, hz = half_turn_normal_to(ux, uy, uz)
    opposite = n2 == vm.like(ux, 0.0)  # no axis from the pair itself
    w = hw if opposite else w
    cx = hx if opposite else cx
    cy = hy if opposite else cy
    cz = hz if opposite else cz
    n2 = hx * hx + hy * hy + hz * hz if opposite else n2
    n = sqrt(n2) * scalar.canonical_sign(w, cx, cy, cz)
    return w / n, cx / n, cy / n, cz / n


@inline
def matrix_quaternion(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """:func:`.scalar.from_matrix` (Shepperd/Markley, ``w >= 0``) with selects for its branches.

    The same four candidates and the same choice among them (the result within
    an ulp: one division by the norm, then products); without a branch a loop
    over matrices vectorizes.
    """
    one = vm.like(m00, 1.0)
    tr = m00 + m11 + m22
    bt = (tr >= m00) & (tr >= m11) & (tr >= m22)
    bx = ~bt & (m00 >= m11) & (m00 >= m22)
    by = ~bt & ~bx & (m11 >= m22)
    dx, dy, dz = m21 - m12, m02 - m20, m10 - m01  # the differences
    sxy, sxz, syz = m10 + m01, m20 + m02, m21 + m12  # the sums
    w = one + tr if bt else (dx if bx else (dy if by else dz))
    x = dx if bt else (one - tr + (m00 + m00) if bx else (sxy if by else sxz))
    y = dy if bt else (sxy if bx else (one - tr + (m11 + m11) if by else syz))
    z = dz if bt else (sxz if bx else (syz if by else one - tr + (m22 + m22)))
    n = one / sqrt(w * w + x * x + y * y + z * z)
    n = -n if w < vm.like(m00, 0.0) else n
    return w * n, x * n, y * n, z * n
