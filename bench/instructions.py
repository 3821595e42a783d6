"""Instructions per IMU sample of each model, counted by callgrind (repeatable, unlike timings).

    .venv/bin/python bench/instructions.py [--bag BAG] [--rest A B] [--moving A B]

For each model, in 9D and 6D, the filter runs twice under ``valgrind --tool=callgrind``, over
the first ``A`` and the first ``B`` samples of the bag, one sample at a time as in
``bench/cost.py``; the difference of the two counts over ``B - A`` is the cost per sample of
that stretch. The defaults are a stretch at rest and one in motion of BROAD trial 01; the share
of the stretch's samples that the stand-still detector calls rest is printed beside each count.
Takes about 20 minutes. Needs valgrind.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODELS = ('orientation', 'orientation_rate', 'rigid_body')


def inner(bag: str, model: str, use_mag: bool, start: int, n: int) -> None:
    """Run the filter over the first ``n`` samples; print the rest count from ``start`` on."""
    from orientation_estimator.tools.bagio import read_recording
    from orientation_estimator.eval.broad import relative_times
    from orientation_estimator.core import make_filter
    from orientation_estimator.ros.params import ekf_params

    from cost import model_values

    rec = read_recording(bag)
    t, _ = relative_times(rec)
    t = t[:n].tolist()
    gyr, acc, mag = (x[:n].tolist() for x in (rec.gyr, rec.acc, rec.mag))
    f = make_filter(ekf_params({**model_values(model), 'use_mag': use_mag}))
    s = f.state
    rest = 0
    for k in range(len(t)):
        if k >= start:
            rest += s.at_rest
        f.update_imu(t[k], gyr[k], acc[k])
        if use_mag:
            f.update_mag(t[k], mag[k])
    print(f'rest {rest}')


def count(bag: str, model: str, mode: str, start: int, n: int) -> tuple[int, int]:
    """Return (instructions, rest samples from ``start``) of one run under callgrind."""
    with tempfile.TemporaryDirectory() as d:
        # The venv's interpreter re-executes itself at start-up (ros_wheels_bootstrapper), so
        # the children are traced; the last process to finish is the filter's.
        cmd = ['valgrind', '--tool=callgrind', '--trace-children=yes',
               f'--callgrind-out-file={d}/cg.%p', sys.executable, __file__, '--inner', bag,
               model, mode, str(start), str(n)]
        # A fixed hash seed: with a random one two runs differed by 0.1 %, with it by 0.03 %.
        env = {**os.environ, 'PYTHONHASHSEED': '0'}
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    collected = re.findall(r'Collected : (\d+)', out.stderr)
    rest = re.search(r'rest (\d+)', out.stdout)
    if not collected or rest is None:
        raise RuntimeError(f'no count from callgrind:\n{out.stderr[-2000:]}')
    return max(int(c) for c in collected), int(rest.group(1))


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == '--inner':
        bag, model, mode, start, n = sys.argv[2:7]
        inner(bag, model, mode == '9D', int(start), int(n))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--bag', default=str(ROOT.parent / 'shared' / 'broad'
                                         / '01_undisturbed_slow_rotation_A'))
    ap.add_argument('--rest', type=int, nargs=2, default=(3000, 9000), metavar=('A', 'B'))
    ap.add_argument('--moving', type=int, nargs=2, default=(20000, 30000), metavar=('A', 'B'))
    ap.add_argument('--models', nargs='+', default=MODELS, choices=MODELS)
    a = ap.parse_args()
    if shutil.which('valgrind') is None:
        print('valgrind is not installed', file=sys.stderr)
        return 1
    if not Path(a.bag).exists():
        print(f'no bag at {a.bag} (BROAD is looked for in ../shared/broad; give --bag)',
              file=sys.stderr)
        return 1
    print(f'thousands of instructions per IMU sample (callgrind), {a.bag}')
    for model in a.models:
        for mode in ('9D', '6D'):
            cells = []
            for label, (lo, hi) in (('moving', a.moving), ('rest', a.rest)):
                c_lo, _ = count(a.bag, model, mode, lo, lo)
                c_hi, rest = count(a.bag, model, mode, lo, hi)
                per = (c_hi - c_lo) / (hi - lo) / 1e3
                cells.append(f'{label} {per:6.1f} ({rest / (hi - lo):.0%} rest)')
            print(f'  {model:17s} {mode}  ' + '   '.join(cells), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
