"""Start the service as `python -m service` does, optionally with injected faults.

    python -m tests.load.serve          # settings from HAIRNET_* as usual

Test-only switches (environment):
    HAIRNET_TEST_SLOW_S=0.5   every model batch sleeps this long first
    HAIRNET_TEST_POISON=1     a batch holding a latent code whose first two values are
                              0.123 and -0.456 raises inside the model call
"""

from __future__ import annotations

import os
import time

import numpy as np

import service.runtime as runtime
from service.app import main
from service.inference.strand_jobs import run_batch

POISON = (0.123, -0.456)


def faulty_run_batch(model, jobs):
    slow = float(os.environ.get("HAIRNET_TEST_SLOW_S", "0") or 0)
    if slow:
        time.sleep(slow)
    if os.environ.get("HAIRNET_TEST_POISON"):
        for job in jobs:
            z = job.latent
            if z is not None and np.allclose(z[:2], POISON, atol=1e-6):
                raise RuntimeError("injected fault: onnxruntime session raised")
    return run_batch(model, jobs)


if os.environ.get("HAIRNET_TEST_SLOW_S") or os.environ.get("HAIRNET_TEST_POISON"):
    runtime.run_batch = faulty_run_batch  # Runtime.start binds it to the model

if __name__ == "__main__":
    main()
