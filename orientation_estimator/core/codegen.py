"""Straight-line covariance arithmetic for small EKFs, generated once at import.

A 9×9 covariance kept as 45 Python floats (the row-wise upper triangle) and updated by
unrolled expressions costs a few microseconds a step, where numpy spends about 1.5 µs on each
small array operation. Writing those expressions by hand is error-prone, so the functions here
emit them from the sparsity of ``F`` and ``H`` and compile them with ``exec``; ``test_rate.py``
checks every generated function against numpy. Used by :mod:`.rate`.
"""

from __future__ import annotations

from typing import Callable, Sequence


def packed_index(n: int) -> list[list[int]]:
    """Return ``idx[i][j]``: the position of ``P[i, j]`` in the packed upper triangle."""
    idx = [[0] * n for _ in range(n)]
    k = 0
    for i in range(n):
        for j in range(i, n):
            idx[i][j] = idx[j][i] = k
            k += 1
    return idx


def _compile(src: str, name: str) -> Callable:
    scope: dict = {}
    exec(compile(src, f'<generated {name}>', 'exec'), scope)
    fn = scope[name]
    fn.source = src
    return fn


def _unpack(n: int) -> str:
    m = n * (n + 1) // 2
    return '    (' + ', '.join(f'p{t}' for t in range(m)) + ',) = P\n'


def gen_heading(n: int, consider: Sequence[int] = (0, 1)) -> tuple[Callable, Callable]:
    """Return ``prior(P, jx, jy) -> (h, HPHᵀ)`` and ``fuse(P, h, w) -> P'`` for the heading row.

    ``H = [jx, jy, 1, 0, ...]``; ``fuse`` is the Schmidt update with gain ``w h`` (``w = 1/S``)
    on every state but ``consider``: ``P'_ab = P_ab − h_a h_b w`` unless both are considered.
    """
    idx = packed_index(n)
    lines = ['def prior(P, jx, jy):\n', _unpack(n)]
    for i in range(n):
        lines.append(f'    h{i} = jx * p{idx[i][0]} + jy * p{idx[i][1]} + p{idx[i][2]}\n')
    lines.append('    return (' + ', '.join(f'h{i}' for i in range(n))
                 + ',), jx * h0 + jy * h1 + h2\n')
    prior = _compile(''.join(lines), 'prior')
    cons = set(consider)
    lines = ['def fuse(P, h, w):\n', _unpack(n),
             '    (' + ', '.join(f'h{i}' for i in range(n)) + ',) = h\n']
    for i in range(n):
        lines.append(f'    g{i} = h{i} * w\n')
    out = [f'p{idx[a][b]}' if (a in cons and b in cons) else f'p{idx[a][b]} - g{a} * h{b}'
           for a in range(n) for b in range(a, n)]
    lines.append('    return (' + ',\n            '.join(out) + ',)\n')
    return prior, _compile(''.join(lines), 'fuse')


def _block_predict(n: int, rows: Sequence[int], cols: Sequence[int],
                   noise: Sequence[int]) -> list[str]:
    """Statements turning locals ``p*`` into ``F (P + Q̃) Fᵀ`` for ``F = I + E``.

    ``E[rows[i], cols[k]] = dt · R[3 i + k]`` (a 3×3 block, ``T R``); ``Q̃`` is diagonal,
    ``qd[j]`` on state ``noise[j]`` (added before ``F``: see :meth:`.RigidBodyEKF._discretise`
    for why that is ``F P Fᵀ + Q``). Only the rows and columns in ``rows`` change under ``F``:
    ``X = F P`` first, then ``X Fᵀ``.
    """
    idx = packed_index(n)
    r3 = list(rows)
    out = ['    (' + ', '.join(f'r{i}{k}' for i in range(3) for k in range(3)) + ',) = R\n']
    out += [f'    m{i}{k} = dt * r{i}{k}\n' for i in range(3) for k in range(3)]
    out += [f'    p{idx[a][a]} += qd[{j}]\n' for j, a in enumerate(noise)]
    for i, a in enumerate(r3):
        for j in range(n):
            terms = [f'p{idx[a][j]}'] + [f'm{i}{k} * p{idx[cols[k]][j]}' for k in range(3)]
            out.append(f'    x{a}_{j} = ' + ' + '.join(terms) + '\n')
    for a in range(n):
        for b in range(a, n):
            if a in r3 and b in r3:
                ib = r3.index(b)
                e = f'x{a}_{b} + ' + ' + '.join(f'x{a}_{cols[k]} * m{ib}{k}' for k in range(3))
            elif a in r3:
                e = f'x{a}_{b}'
            else:
                continue
            out.append(f'    p{idx[a][b]} = {e}\n')
    return out


def _block_scalar(n: int, cols: Sequence[int], y: str, r: str) -> list[str]:
    """Statements of one scalar update ``H = Σ e_c`` on locals ``p*``, ``d*``."""
    idx = packed_index(n)
    out = [f'    h{i} = ' + ' + '.join(f'p{idx[i][c]}' for c in cols) + '\n' for i in range(n)]
    out.append('    w = 1.0 / (' + ' + '.join(f'h{c}' for c in cols) + f' + {r})\n')
    out.append(f'    e = ({y} - ' + ' - '.join(f'd{c}' for c in cols) + ') * w\n')
    out.append('    ' + ', '.join(f'g{i}' for i in range(n)) + ' = '
               + ', '.join(f'h{i} * w' for i in range(n)) + '\n')
    for a in range(n):
        for b in range(a, n):
            out.append(f'    p{idx[a][b]} -= g{a} * h{b}\n')
    out.append('    ' + ', '.join(f'd{i}' for i in range(n)) + ' = '
               + ', '.join(f'd{i} + h{i} * e' for i in range(n)) + '\n')
    return out


def gen_sequence(n: int, name: str, rows: Sequence[Sequence[int]],
                 predict: tuple[Sequence[int], Sequence[int], Sequence[int]] | None = None
                 ) -> Callable:
    """Return ``name(P, D, ys, r[, R, dt, qd]) -> (P', D')``: scalar updates in sequence.

    Row ``j`` is ``H = Σ_{c ∈ rows[j]} e_c`` with innovation ``ys[j]`` (at the uncorrected
    state; the correction ``D`` accumulated so far is subtracted) and variance ``r``: gain
    ``k = P Hᵀ / S``, ``P ← P − k H P``, ``D ← D + k (y − H D)``. With ``predict = (rows,
    cols, noise)`` the prediction of :func:`_block_predict` runs first. ``P`` is unpacked and
    packed once for the whole sequence.
    """
    m = n * (n + 1) // 2
    args = 'P, D, ys, r' + (', R, dt, qd' if predict else '')
    lines = [f'def {name}({args}):\n', _unpack(n),
             '    (' + ', '.join(f'd{i}' for i in range(n)) + ',) = D\n',
             ('    (' + ', '.join(f'y{j}' for j in range(len(rows))) + ',) = ys\n'
              if rows else '')]
    if predict:
        lines += _block_predict(n, *predict)
    for j, cols in enumerate(rows):
        lines += _block_scalar(n, cols, f'y{j}', 'r')
    lines.append('    return (' + ', '.join(f'p{t}' for t in range(m)) + ',), ('
                 + ', '.join(f'd{i}' for i in range(n)) + ',)\n')
    return _compile(''.join(lines), name)
