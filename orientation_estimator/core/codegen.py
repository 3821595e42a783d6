"""Straight-line covariance arithmetic for small EKFs, generated as readable Python source.

A 9×9 covariance kept as 45 Python floats (the row-wise upper triangle) and updated by
unrolled expressions costs a few microseconds a step, where numpy spends about 1.5 µs on each
small array operation. Writing those expressions by hand is error-prone, so the functions here
emit them from the sparsity of ``F`` and ``H``. The model ``orientation_rate`` runs the checked-in
modules they produce, :mod:`.models.rate_predict` and :mod:`.models.rate_updates`; regenerate
them with

    python orientation_estimator/core/codegen.py

(``test_codegen.py`` checks that this reproduces the files, and every kernel against numpy).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Sequence

WIDTH = 99
"""Longest generated line (the package's flake8 setting)."""


def packed_index(n: int) -> list[list[int]]:
    """Return ``idx[i][j]``: the position of ``P[i, j]`` in the packed upper triangle."""
    idx = [[0] * n for _ in range(n)]
    k = 0
    for i in range(n):
        for j in range(i, n):
            idx[i][j] = idx[j][i] = k
            k += 1
    return idx


def compile_source(src: str, name: str) -> Callable:
    """Compile generated source and return its function ``name`` (to try a variant out)."""
    scope: dict = {}
    exec(compile(src, f'<generated {name}>', 'exec'), scope)
    fn = scope[name]
    fn.source = src
    return fn


def _tuple(head: str, items: Sequence[str], tail: str) -> str:
    """Return ``head(item, item, ...,)tail`` wrapped at :data:`WIDTH`, visually indented."""
    pad = ' ' * (len(head) + 1)
    lines, cur = [], head + '('
    for k, it in enumerate(items):
        tok = it + ','
        room = WIDTH - (len(tail) + 1 if k == len(items) - 1 else 0)
        if cur.strip(' (') and len(cur) + 1 + len(tok) > room:
            lines.append(cur)
            cur = pad + tok
        else:
            cur = cur + tok if cur.endswith('(') else cur + ' ' + tok
    return '\n'.join(lines + [cur + ')' + tail]) + '\n'


def _assign(lhs: Sequence[str], rhs: Sequence[str]) -> list[str]:
    """Return ``(lhs, ...) = (rhs, ...)``: every expression is read before any is stored."""
    left = _tuple('    ', lhs, ' =').rstrip('\n').split('\n')
    return ['\n'.join(left[:-1]) + '\n' if len(left) > 1 else '',
            _tuple(left[-1] + ' ', rhs, '')]


def _unpack(n: int) -> str:
    m = n * (n + 1) // 2
    return _tuple('    ', [f'p{t}' for t in range(m)], ' = P')


def source_heading(n: int, consider: Sequence[int] = (0, 1), prior: str = 'prior',
                   fuse: str = 'fuse') -> tuple[str, str]:
    """Return the source of ``prior(P, jx, jy) -> (h, HPHᵀ)`` and ``fuse(P, h, w) -> P'``.

    The heading row is ``H = [jx, jy, 1, 0, ...]``; ``fuse`` is the Schmidt update with gain
    ``w h`` (``w = 1/S``) on every state but ``consider``: ``P'_ab = P_ab − h_a h_b w`` unless
    both are considered.
    """
    idx = packed_index(n)
    lines = [f'def {prior}(P, jx, jy):\n', _unpack(n)]
    for i in range(n):
        lines.append(f'    h{i} = jx * p{idx[i][0]} + jy * p{idx[i][1]} + p{idx[i][2]}\n')
    lines.append(_tuple('    h = ', [f'h{i}' for i in range(n)], ''))
    lines.append('    return h, jx * h0 + jy * h1 + h2\n')
    src_prior = ''.join(lines)
    cons = set(consider)
    lines = [f'def {fuse}(P, h, w):\n', _unpack(n),
             _tuple('    ', [f'h{i}' for i in range(n)], ' = h')]
    lines += [f'    g{i} = h{i} * w\n' for i in range(n)]
    out = [f'p{idx[a][b]}' if (a in cons and b in cons) else f'p{idx[a][b]} - g{a} * h{b}'
           for a in range(n) for b in range(a, n)]
    lines.append(_tuple('    return ', out, ''))
    return src_prior, ''.join(lines)


def gen_heading(n: int, consider: Sequence[int] = (0, 1)) -> tuple[Callable, Callable]:
    """Compile :func:`source_heading` (see there)."""
    prior, fuse = source_heading(n, consider)
    return compile_source(prior, 'prior'), compile_source(fuse, 'fuse')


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
    out = [_tuple('    ', [f'r{i}{k}' for i in range(3) for k in range(3)], ' = R')]
    out += [f'    m{i}{k} = dt * r{i}{k}\n' for i in range(3) for k in range(3)]
    out += [f'    p{idx[a][a]} += qd[{j}]\n' for j, a in enumerate(noise)]
    used = {(a, b) for a in r3 for b in range(a, n)}
    used |= {(a, cols[k]) for a in r3 for k in range(3)}
    for i, a in enumerate(r3):
        for j in range(n):
            if (a, j) not in used:
                continue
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
    out += _assign([f'g{i}' for i in range(n)], [f'h{i} * w' for i in range(n)])
    out += [f'    p{idx[a][b]} -= g{a} * h{b}\n' for a in range(n) for b in range(a, n)]
    out += _assign([f'd{i}' for i in range(n)], [f'd{i} + h{i} * e' for i in range(n)])
    return out


def source_sequence(n: int, name: str, rows: Sequence[Sequence[int]],
                    predict: tuple[Sequence[int], Sequence[int], Sequence[int]] | None = None
                    ) -> str:
    """Return the source of ``name(P, D, ys, r[, R, dt, qd]) -> (P', D')``: scalar updates.

    Row ``j`` is ``H = Σ_{c ∈ rows[j]} e_c`` with innovation ``ys[j]`` (at the uncorrected
    state; the correction ``D`` accumulated so far is subtracted) and variance ``r``: gain
    ``k = P Hᵀ / S``, ``P ← P − k H P``, ``D ← D + k (y − H D)``. With ``predict = (rows,
    cols, noise)`` the prediction of :func:`_block_predict` runs first. ``P`` is unpacked and
    packed once for the whole sequence.
    """
    m = n * (n + 1) // 2
    args = 'P, D, ys, r' + (', R, dt, qd' if predict else '')
    lines = [f'def {name}({args}):\n', _unpack(n),
             _tuple('    ', [f'd{i}' for i in range(n)], ' = D'),
             (_tuple('    ', [f'y{j}' for j in range(len(rows))], ' = ys') if rows else '')]
    if predict:
        lines += _block_predict(n, *predict)
    for j, cols in enumerate(rows):
        lines += _block_scalar(n, cols, f'y{j}', 'r')
    lines.append(_tuple('    P = ', [f'p{t}' for t in range(m)], ''))
    lines.append(_tuple('    D = ', [f'd{i}' for i in range(n)], ''))
    lines.append('    return P, D\n')
    return ''.join(lines)


def gen_sequence(n: int, name: str, rows: Sequence[Sequence[int]],
                 predict: tuple[Sequence[int], Sequence[int], Sequence[int]] | None = None
                 ) -> Callable:
    """Compile :func:`source_sequence` (see there)."""
    return compile_source(source_sequence(n, name, rows, predict), name)


# What orientation_rate runs (its error state [δθ_w, δω, δb_g]): the prediction
# F (P + Q̃) Fᵀ, F = I + [T R on (θ, ω)], Q̃ on ω and b_g, then the gyroscope rows ω_j + b_j;
# the tilt rows δθ_x, δθ_y; the zero-rate rows ω_j = 0 at rest; the heading (tilt considered).
RATE_STATES = 9
RATE_KERNELS = (
    ('predict_gyro', [(3, 6), (4, 7), (5, 8)], ((0, 1, 2), (3, 4, 5), (3, 4, 5, 6, 7, 8))),
    ('tilt', [(0,), (1,)], None),
    ('still', [(3,), (4,), (5,)], None),
)
RATE_MODULES = {
    'rate_predict': ('the prediction and the gyroscope rows', ('predict_gyro',)),
    'rate_updates': ('the tilt, zero-rate and heading rows', ('tilt', 'still', 'heading')),
}
"""The generated modules in :mod:`.models`: ``(what they hold, their kernels)``."""
_MODELS_DIR = Path(__file__).resolve().parent / 'models'


def render_rate_module(module: str) -> str:
    """Return the text of the generated module ``module`` (a key of :data:`RATE_MODULES`)."""
    what, kernels = RATE_MODULES[module]
    parts = [f'"""Generated kernels of ``orientation_rate``: {what}. Do not edit.\n\n'
             'Regenerate with ``python orientation_estimator/core/codegen.py``. ``P`` is the '
             'packed upper\ntriangle of the 9×9 covariance over ``[δθ_w, δω, δb_g]``, ``D`` '
             'the error-state correction.\n"""\n']
    for name, rows, predict in RATE_KERNELS:
        if name in kernels:
            parts.append('\n\n' + source_sequence(RATE_STATES, name, rows, predict))
    if 'heading' in kernels:
        prior, fuse = source_heading(RATE_STATES, (0, 1), 'heading_prior', 'heading_fuse')
        parts += ['\n\n' + prior, '\n\n' + fuse]
    return ''.join(parts)


def rate_module_path(module: str) -> Path:
    """Return where the generated module ``module`` is checked in."""
    return _MODELS_DIR / f'{module}.py'


def main(argv: list[str] | None = None) -> int:
    """Write the generated modules (``--check``: only compare; 1 if one differs)."""
    args = sys.argv[1:] if argv is None else argv
    differ = 0
    for module in RATE_MODULES:
        text, path = render_rate_module(module), rate_module_path(module)
        if '--check' in args:
            differ |= path.read_text() != text
        else:
            path.write_text(text)
            print(f'wrote {path}')
    return int(differ)


if __name__ == '__main__':
    sys.exit(main())
