"""Load every compiled kernel a run uses, or compile it once into numba's on-disk cache where that is stale.

    python -m hn_pin.warm        # once per host after installing hn-pin (or in the image build): then no
                                 # process there compiles, every one loads the cached machine code

hn-pin's numba kernels (hn_pin.kernels, the J211 filter's passes, the rating's DTW and the HIC search) are
compiled with ``cache=True``: the machine code is written under ``$NUMBA_CACHE_DIR`` if set, else beside the installed
modules (``__pycache__``) where that folder is writable, else in numba's user cache folder, keyed by the
source file, the argument types and the CPU. The first process to call a kernel after an installation (or
an edit of its module) compiles it, about 30 s for all of them on 2 cores; every later process loads it
(numba's start-up, ~0.7 s, then ~10 ms a kernel). :func:`warm_up` makes that first call on a tiny run, the
way the pipelines, the batch engine and the sweeps call them, so that the compiling happens once and before
any worker needs it: the sweep's local cluster calls it before it forks its workers, which then hold the
loaded kernels from the start.
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace

__all__ = ["warm_up"]

#: Integration steps of the warm-up run: past a Jacobian refresh and the 5 ms a rating needs at 10 kHz.
STEPS = 60


def warm_up() -> float:
    """One tiny frontal run through the batch engine (one thread) and the single-run integrator, every channel,
    rated and filtered: every kernel they call is loaded, or compiled into the cache. Returns its wall time
    (s)."""
    t0 = time.perf_counter()
    import numpy as np

    from . import runner
    from .batch import simulate_batch
    from .channels import CHANNELS, C
    from .criteria import hic
    from .j211 import cfc_filter
    from .scoring import iso18571_many

    setup = runner.build(None, "frontal")
    short = replace(setup, t_end=setup.base.t0 + STEPS * setup.dt)
    run = runner.simulate(short)
    res = simulate_batch(short.base, [short.passive] * 2, codes=list(CHANNELS), t_end=short.t_end, dt=short.dt,
                         tone=short.tone, initial=short.initial, threads=1)
    ref = np.sin(300.0 * run.t)  # the model's first milliseconds are near rest: rate a curve near them
    iso18571_many([(run.t, ref, res.t, 1.1 * ref + res.channels[C["head_t1_angle"]][0], None, None)])
    cfc_filter(run.channels[C["head_ax"]], setup.dt, 60)
    hic(run.t, np.abs(ref) * 100.0)  # the compiled HIC search (hn_pin._jit), as a run's criteria take it
    return time.perf_counter() - t0


def main() -> int:
    import numba
    seconds = warm_up()
    where = numba.config.CACHE_DIR or "beside the installed modules (__pycache__) if writable, else numba's user cache"
    print(f"hn-pin kernels ready in {seconds:.1f} s (numba {numba.__version__}, cache: {where})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
