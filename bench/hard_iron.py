"""Online hard-iron refinement on BROAD's magnet trials: with and without, 9D total RMSE.

Run as ``.venv/bin/python bench/hard_iron.py [--broad ../shared/broad]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.eval.broad import (evaluate, mean_over_trials, ours,  # noqa: E402
                                              trial_dirs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(Path(__file__).resolve().parents[2] / 'shared'
                                           / 'broad'))
    a = ap.parse_args()
    trials = [t for t in trial_dirs(a.broad) if 'magnet' in t.name]
    if not trials:
        print(f'no magnet trials in {a.broad}', file=sys.stderr)
        return 2
    out = {}
    for online in (False, True):
        res = evaluate(a.broad, ours({'mag_hard_iron_online': online}), modes=(True,),
                       trials=trials)
        name = 'online' if online else 'static'
        out[name] = {t: r['9D']['total'] for t, r in res.items()}
        out[name]['mean'] = mean_over_trials(res, '9D', 'total')
    print(f'{"trial":40s}{"static":>10s}{"online":>10s}')
    for t in sorted(out['static']):
        print(f'{t[:40]:40s}{out["static"][t]:10.3f}{out["online"][t]:10.3f}')
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
