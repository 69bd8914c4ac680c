"""``rlcourse bench jack``: Jack's car rental solved by policy iteration (S&B Example 4.2).

Times `rlcourse.envs.car_rental.solve`: the chosen model built and solved by
`rlcourse.dp.policy_iteration` (exact linear-solve evaluation) from the do-nothing policy.
The last stdout line (with ``--json``) is one object:

    seconds        model building and policy iteration together (fastest of --repeat runs)
    improvements   policy improvement steps that changed the policy (S&B Fig 4.2: 4)
    policy         21 x 21 nested list of net moves, row i = cars at location 1, column j =
                   cars at location 2, positive = cars moved from location 1 to 2
    value          21 x 21 nested list of v_pi* in dollars, same layout

The fastest of several runs is reported because other processes on a shared machine can
only slow a run down. Linear algebra runs on one BLAS thread: on a busy machine
OpenBLAS's threads fight for the cores and make the 441 x 441 solve ten times slower.
"""

import ctypes
import glob
import os
import sys
import time

import numpy as np

from rlcourse_machinery import arguments


def add_arguments(parser):
    parser.add_argument("--variant", choices=["exact", "truncated", "constant-returns"],
                        default="exact",
                        help="exact: Poisson tails kept (default); truncated: Poisson sums cut "
                             "at 10 as in Zhang's chapter04/car_rental.py; constant-returns: also "
                             "returns fixed at their means")
    parser.add_argument("--repeat", type=int, action=arguments.COUNT, default=3,
                        help="runs to time; the fastest is reported (default 3)")


def _one_blas_thread():
    """Ask numpy's OpenBLAS for one thread; returns True when it could be set."""
    libs = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for path in glob.glob(os.path.join(libs, "libscipy_openblas*.so*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                       "openblas_set_num_threads64_", "openblas_set_num_threads"):
            setter = getattr(lib, symbol, None)
            if setter is not None:
                setter(1)
                return True
    return False


def solve(variant):
    """Build the model and run policy iteration from the do-nothing policy."""
    from rlcourse.envs import car_rental

    return car_rental.solve(variant)


def run(args):
    from rlcourse.envs import car_rental

    one_thread = _one_blas_thread()
    times, result = [], None
    for index in range(args.repeat):
        start = time.perf_counter()
        result = solve(args.variant)
        times.append(time.perf_counter() - start)
        print(f"run {index + 1}/{args.repeat}: {times[-1]:.3f} s", file=sys.stderr)
    return {
        "variant": args.variant,
        "seconds": round(min(times), 4),
        "seconds_all": [round(t, 4) for t in times],
        "improvements": int(result.improvements),
        "policy": car_rental.policy_grid(result.policy).tolist(),
        "value": np.round(car_rental.value_grid(result.V), 6).tolist(),
        "blas_threads": 1 if one_thread else None,
    }
