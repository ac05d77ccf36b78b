import os

import torch as th

# pytest-xdist runs one worker per core: one torch thread each avoids oversubscribing the cores
# (subprocesses started by the tests inherit OMP_NUM_THREADS).
os.environ.setdefault("OMP_NUM_THREADS", "1")
th.set_num_threads(1)
