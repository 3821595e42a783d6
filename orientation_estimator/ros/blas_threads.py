"""One BLAS thread for the node's process: imported by :mod:`.node` before numpy is.

``rigid_body`` multiplies 21×21 matrices at the IMU rate. With OpenBLAS's default thread pool
a worker spun between those calls (it busy-waits for the next one): the node's CPU was 3.5–4
times higher at 200 Hz (8.3–10.6 s of CPU over 8 s against 2.1–2.95 s) and on two cores it lost
IMU messages (review ux22 H1). Matrices this small gain nothing from threads. A value the user
set in the environment wins; where numpy was loaded before this module, nothing changes.
"""

import os

for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_name, '1')
