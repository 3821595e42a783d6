"""Cut the bundled demo sample out of a BROAD trial (run once by the maintainers).

    python bench/make_sample.py ../shared/broad/09_undisturbed_fast_rotation_with_breaks_B

Copies the raw messages of all topics between ``--start`` and ``--start + --duration`` seconds
(relative to the first message) unchanged into an MCAP bag under
``data/broad_sample/``, with a sidecar JSON whose movement intervals are
clipped to the excerpt. The data are CC BY 4.0 (see the README written beside them).
"""

import argparse
import json
import shutil
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

OUT = Path(__file__).resolve().parents[1] / 'data'
NAME = 'broad_sample'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('trial', type=Path)
    ap.add_argument('--start', type=float, default=20.0)
    ap.add_argument('--duration', type=float, default=60.0)
    a = ap.parse_args()
    side = json.loads(a.trial.with_suffix('.json').read_text())
    t0 = side['t0_ns']
    lo, hi = t0 + int(a.start * 1e9), t0 + int((a.start + a.duration) * 1e9)
    dst = OUT / NAME
    if dst.exists():
        shutil.rmtree(dst)
    ts = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)   # zstd MCAP chunks
    with AnyReader([a.trial], default_typestore=ts) as r, w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in r.connections}
        counts: dict[str, int] = {}
        for c, t, raw in r.messages(start=lo, stop=hi):
            w.write(conns[c.id], t, raw)
            counts[c.topic] = counts.get(c.topic, 0) + 1
    iv = [[max(x, lo), min(y, hi - 1)] for x, y in side['movement_intervals_ns']
          if y > lo and x < hi]
    meta = {k: side[k] for k in ('trial', 'description', 'groups', 'sampling_rate', 'source')}
    meta.update({'excerpt_start_s': a.start, 'excerpt_duration_s': a.duration,
                 'movement_intervals_ns': iv, 'message_counts': counts})
    (OUT / f'{NAME}.json').write_text(json.dumps(meta, indent=1) + '\n')
    print(dst, counts)


if __name__ == '__main__':
    main()
