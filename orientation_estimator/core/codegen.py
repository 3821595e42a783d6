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


def gen_predict(n: int, rows: Sequence[int], cols: Sequence[int]) -> Callable:
    """Return ``predict(P, m, qd, c)``: packed ``F P Fᵀ + Q`` for ``F = I + E``.

    ``E[rows[i], cols[k]] = m[3 i + k]`` (a 3×3 block, e.g. ``T R``), ``qd`` the diagonal of
    ``Q`` (length ``n``) and ``c`` the factor of its off-diagonal block
    ``Q[rows, cols] = c · m``.
    """
    idx = packed_index(n)
    r3 = list(rows)
    lines = ['def predict(P, m, qd, c):\n', _unpack(n),
             '    (' + ', '.join(f'm{i}{k}' for i in range(3) for k in range(3)) + ',) = m\n']
    # X = F P: only the rows in `rows` change.
    for i, a in enumerate(r3):
        for j in range(n):
            terms = [f'p{idx[a][j]}'] + [f'm{i}{k} * p{idx[cols[k]][j]}' for k in range(3)]
            lines.append(f'    x{a}_{j} = ' + ' + '.join(terms) + '\n')
    out = []
    for a in range(n):
        for b in range(a, n):
            if a in r3 and b in r3:
                ib = r3.index(b)
                e = f'x{a}_{b} + ' + ' + '.join(f'x{a}_{cols[k]} * m{ib}{k}' for k in range(3))
            elif a in r3:
                e = f'x{a}_{b}'
            elif b in r3:
                e = f'x{b}_{a}'
            else:
                e = f'p{idx[a][b]}'
            if a == b:
                e += f' + qd[{a}]'
            if a in r3 and b in cols:
                e += f' + c * m{r3.index(a)}{list(cols).index(b)}'
            out.append(e)
    lines.append('    return (' + ',\n            '.join(out) + ',)\n')
    return _compile(''.join(lines), 'predict')


def gen_update(n: int, cols: Sequence[int]) -> Callable:
    """Return ``update(P, D, y, r) -> (P', D')`` for one scalar measurement ``H = Σ e_c``.

    ``D`` is the error-state correction accumulated so far (length ``n``), ``y`` the innovation
    at the uncorrected state and ``r`` its noise variance: the innovation at the corrected
    state is ``y − H D``, the gain ``k = P Hᵀ / S``, and ``D' = D + k (y − H D)``.
    """
    idx = packed_index(n)
    lines = ['def update(P, D, y, r):\n', _unpack(n),
             '    (' + ', '.join(f'd{i}' for i in range(n)) + ',) = D\n']
    for i in range(n):
        lines.append(f'    h{i} = ' + ' + '.join(f'p{idx[i][c]}' for c in cols) + '\n')
    lines.append('    w = 1.0 / (' + ' + '.join(f'h{c}' for c in cols) + ' + r)\n')
    lines.append('    e = (y - ' + ' - '.join(f'd{c}' for c in cols) + ') * w\n')
    lines.append('    ' + ', '.join(f'k{i}' for i in range(n)) + ' = '
                 + ', '.join(f'h{i} * w' for i in range(n)) + '\n')
    out = [f'p{idx[a][b]} - k{a} * h{b}' for a in range(n) for b in range(a, n)]
    lines.append('    return (' + ',\n            '.join(out) + ',), ('
                 + ', '.join(f'd{i} + h{i} * e' for i in range(n)) + ')\n')
    return _compile(''.join(lines), 'update')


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
