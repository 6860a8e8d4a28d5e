"""A compiled 2-D Fast Marching Method that gives scikit-fmm's values bit for bit, faster.

Every FMM field of the loop (the local planner's travel-time fields, the geodesic oracle's
distance fields) went through scikit-fmm, whose general N-d marcher and Python wrapper (masked
arrays in and out, a 64-bit flag array per call) take 1.1-1.8x as long as this module on grids
of the loop's sizes (docs/results.md#performance has the A/B figures, of the march and of the
loop). This module marches the same scheme, on 2-D grids only, in numba:

- Sethian's FMM: the sources frozen at 0; the band seeded from the cells next to them; then the
  smallest tentative value frozen, *together with every other cell of exactly that value*, and
  only then their neighbours updated from the frozen set.
- Updates as scikit-fmm (2025.6) makes them: the first-order upwind quadratic; the second-order
  one with the one-sided stencil ``(4 u1 - u2) / 3`` where the second neighbour is frozen and no
  larger than the first (a second neighbour found for one side is kept when the other side gives
  a smaller first one: scikit-fmm does so, and bit-for-bit agreement needs it); the cell beyond
  a frozen neighbour updated again for its new second-order stencil. A quadratic without a real
  root falls back from second to first order (some of the tests' grids do), and from first order
  to the parabola's vertex -b / 2a (kept for parity; in first order the frozen neighbours of a
  cell never differ by more than its own step, so the root exists). The same floating-point
  operations run in the same order.

Cells of equal value freeze as one batch and an update reads only the frozen set, so the field
does not depend on how a heap orders ties: any correct min-heap gives the same values.
``tests/test_marching.py`` compares this module with scikit-fmm bit for bit on random grids
and on the loop's own fields. Without numba the callers use scikit-fmm itself. Start placement
(``scene/starts.py``, once per episode) keeps scikit-fmm: its source is a level-set crossing
between cells, an initialisation this module does not have.
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

FAR, NARROW, FROZEN, MASK = 0, 1, 2, 3
_BIG = np.finfo(np.float64).max  # scikit-fmm's "no value"
_ONE_THIRD = 1.0 / 3.0
_AA = 9.0 / 4.0

# Return codes of the marcher.
OK, NO_SOURCE = 0, 1

if numba is not None:
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")  # helpers: no call or refcount overhead

    # A binary min-heap of (key, cell) with each cell's slot in ``where``, so that a narrow cell's
    # key can change in place. Sifts move a hole instead of swapping entries.
    @_inline
    def _heap_place(keys, cells, where, k, key, cell):
        keys[k] = key
        cells[k] = cell
        where[cell] = k

    @_inline
    def _heap_up(keys, cells, where, k, key, cell):
        """Put (key, cell) at slot k or above it."""
        while k > 0:
            parent = (k - 1) >> 1
            if not key < keys[parent]:
                break
            _heap_place(keys, cells, where, k, keys[parent], cells[parent])
            k = parent
        _heap_place(keys, cells, where, k, key, cell)

    @_inline
    def _heap_down(keys, cells, where, k, key, cell, n):
        """Put (key, cell) at slot k or below it, within the first n slots."""
        while True:
            child = 2 * k + 1
            if child >= n:
                break
            if child + 1 < n and keys[child + 1] < keys[child]:
                child += 1
            if not keys[child] < key:
                break
            _heap_place(keys, cells, where, k, keys[child], cells[child])
            k = child
        _heap_place(keys, cells, where, k, key, cell)

    @_inline
    def _heap_set(keys, cells, where, cell, key, n):
        """Change the key of a cell in the heap."""
        k = where[cell]
        if key < keys[k]:
            _heap_up(keys, cells, where, k, key, cell)
        else:
            _heap_down(keys, cells, where, k, key, cell, n)

    @_inline
    def _coefficients(i, h, w, flag, value, order, idx2_r, idx2_c):
        """(a, b, c) of the upwind quadratic a u^2 + b u + c (before the right-hand side) of cell
        i from its frozen neighbours."""
        r = i // w
        c = i - r * w
        a = 0.0
        b = 0.0
        cc = 0.0
        for dim in range(2):
            idx2 = idx2_r if dim == 0 else idx2_c
            coord = r if dim == 0 else c
            size = h if dim == 0 else w
            shift = w if dim == 0 else 1
            value1 = _BIG
            value2 = _BIG
            for j in (-1, 1):
                nc = coord + j
                if nc < 0 or nc >= size:
                    continue
                n = i + j * shift
                if flag[n] != FROZEN:
                    continue
                if abs(value[n]) < abs(value1):
                    value1 = value[n]
                    if order == 2:
                        nc2 = coord + 2 * j
                        if 0 <= nc2 < size:
                            n2 = i + 2 * j * shift
                            # value2 is not reset when the other side gives a smaller value1
                            # without a second neighbour: the reference scheme keeps it too.
                            if flag[n2] == FROZEN and ((value[n2] <= value1 and value1 >= 0) or (value[n2] >= value1 and value1 <= 0)):
                                value2 = value[n2]
            if value2 < _BIG:
                tp = _ONE_THIRD * (4 * value1 - value2)
                a += idx2 * _AA
                b -= idx2 * 2 * _AA * tp
                cc += idx2 * _AA * (tp * tp)
            elif value1 < _BIG:
                a += idx2
                b -= idx2 * 2 * value1
                cc += idx2 * (value1 * value1)
        return a, b, cc

    @_inline
    def _update(i, h, w, flag, value, speed, travel, order, idx2_r, idx2_c):
        """Tentative value of cell i from its frozen neighbours. Where the quadratic has no real
        root, the first-order update replaces the second-order one, and the first-order one
        takes the parabola's vertex -b / 2a."""
        a, b, cc = _coefficients(i, h, w, flag, value, order, idx2_r, idx2_c)
        cc -= 1 / (speed[i] * speed[i]) if travel else 1
        det = b * b - 4 * a * cc
        if det >= 0:
            return (-b + np.sqrt(det)) / 2.0 / a  # phi > 0 off the sources: the + root
        if order == 2:
            a, b, cc = _coefficients(i, h, w, flag, value, 1, idx2_r, idx2_c)
            cc -= 1 / (speed[i] * speed[i]) if travel else 1
            det = b * b - 4 * a * cc
            if det >= 0:
                return (-b + np.sqrt(det)) / 2.0 / a
        return -b / (2.0 * a)

    @_jit
    def _march(flag, value, speed, travel, order, narrow, idx2_r, idx2_c):
        """March in place: ``flag`` (FAR / FROZEN sources / MASK), ``value`` (0 at the sources).
        Cells not frozen at the end get ``inf``. Returns a code (OK, NO_SOURCE, ...)."""
        h, w = flag.shape
        flag = flag.ravel()
        value = value.ravel()
        speed = speed.ravel()
        size = h * w
        n_frozen = 0
        n_far = 0
        for i in range(size):
            if flag[i] == FROZEN:
                n_frozen += 1
            elif flag[i] == FAR:
                n_far += 1
        keys = np.empty(max(n_far, 1), dtype=np.float64)
        cells = np.empty(max(n_far, 1), dtype=np.int64)
        where = np.empty(size, dtype=np.int64)  # heap slot of each narrow cell
        n = 0
        # Seed the band: every far cell next to a frozen one, in index order.
        for i in range(size):
            if flag[i] != FAR:
                continue
            r = i // w
            c = i - r * w
            seeded = ((r > 0 and flag[i - w] == FROZEN) or (r < h - 1 and flag[i + w] == FROZEN)
                      or (c > 0 and flag[i - 1] == FROZEN) or (c < w - 1 and flag[i + 1] == FROZEN))
            if seeded:
                d = _update(i, h, w, flag, value, speed, travel, order, idx2_r, idx2_c)
                flag[i] = NARROW
                value[i] = d
                _heap_up(keys, cells, where, n, abs(d), i)
                n += 1
        if n_frozen == 0:
            return NO_SOURCE
        batch = np.empty(max(n_far, 1), dtype=np.int64)
        while n > 0:
            top = keys[0]
            if narrow != 0 and abs(top) > narrow:
                break
            m = 0
            # Freeze the smallest value and every other cell of exactly that value.
            while n > 0 and (m == 0 or keys[0] == top):
                cell = cells[0]
                n -= 1
                if n > 0:
                    _heap_down(keys, cells, where, 0, keys[n], cells[n], n)
                flag[cell] = FROZEN
                batch[m] = cell
                m += 1
            for k in range(m):
                cell = batch[k]
                r = cell // w
                c = cell - r * w
                for dim in range(2):
                    coord = r if dim == 0 else c
                    size_d = h if dim == 0 else w
                    shift = w if dim == 0 else 1
                    for j in (-1, 1):
                        nc = coord + j
                        if nc < 0 or nc >= size_d:
                            continue
                        nb = cell + j * shift
                        f = flag[nb]
                        if f == NARROW or f == FAR:
                            d = _update(nb, h, w, flag, value, speed, travel, order, idx2_r, idx2_c)
                            if d != 0:
                                value[nb] = d
                                if f == NARROW:
                                    _heap_set(keys, cells, where, nb, abs(d), n)
                                else:
                                    flag[nb] = NARROW
                                    _heap_up(keys, cells, where, n, abs(d), nb)
                                    n += 1
                        if order == 2 and f == FROZEN:
                            # The cell beyond a frozen neighbour gains a second-order stencil.
                            nc2 = coord + 2 * j
                            if 0 <= nc2 < size_d:
                                nb2 = cell + 2 * j * shift
                                if flag[nb2] == NARROW:
                                    d = _update(nb2, h, w, flag, value, speed, travel, order, idx2_r, idx2_c)
                                    if d != 0:
                                        value[nb2] = d
                                        _heap_set(keys, cells, where, nb2, abs(d), n)
        for i in range(size):
            if flag[i] != FROZEN:
                value[i] = np.inf
        return OK

else:  # pragma: no cover
    _march = None


def available() -> bool:
    return _march is not None


def march(free: np.ndarray, sources: np.ndarray, speed: np.ndarray | None = None, dx: float = 1.0,
          order: int = 1, narrow: float = 0.0) -> np.ndarray | None:
    """Distance (``speed`` None) or travel time (``speed`` > 0 on the free cells) from ``sources``
    through ``free`` (the sources must be free cells), ``inf`` where the march does not reach;
    None without sources. ``narrow`` > 0 stops the march past that value, as scikit-fmm's
    narrow band does."""
    if order not in (1, 2):
        raise ValueError(f"FMM order must be 1 or 2, not {order}")
    flag = np.where(free, np.int8(FAR), np.int8(MASK))
    flag[sources] = FROZEN
    value = np.zeros(free.shape, dtype=np.float64)
    travel = speed is not None
    speed_arr = np.ascontiguousarray(speed, dtype=np.float64) if travel else np.ones((1, 1))
    idx2 = 1 / float(dx) / float(dx)
    code = _march(flag, value, speed_arr, travel, int(order), float(narrow), idx2, idx2)
    return value if code == OK else None
