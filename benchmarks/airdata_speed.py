"""Speed of one ATS-UKF step (benchmarks/airdata_speed.py -> docs/airdata.md, docs/benchmarks.md).

Target (issue 4): one filter step <= 150 us on one core, i.e. one aircraft at 100 Hz <= 1.5 % of
a core. Measured on the samples of a simulated Table 1 flight (so UKF and RTS-UKF steps both
occur): the bare filter step (``AtsUkf.step``: sigma points, propagation of all 13 in one
vectorised call, 25-point output prediction, FDI, update) per mode, and the whole pipeline step
(input gathering, OFC, characterisation, verdicts, series). The machine is shared, so each
figure is the best of ``--repeat`` passes (the least-disturbed one), in process CPU time
(``time.process_time``) per step of a whole 70 s pass.

    python benchmarks/airdata_speed.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from airdata_common import drive  # noqa: E402

from groundfdi.methods.ats_ukf import AtsConfig, AtsUkf, UkfTuning  # noqa: E402
from groundfdi.profile import load_profile  # noqa: E402
from groundfdi.sim import airdata as sa  # noqa: E402


def filter_pass(fl: sa.Flight, variant: str) -> float:
    """CPU time per step of a whole pass; ``ukf``: every step takes the UKF update,
    ``rts``: every step the RTS-UKF fault estimation and update (the ATS-UKF runs one or the
    other per step)."""
    f = AtsUkf(UkfTuning(), AtsConfig(variant=variant), fl.y_m[0].copy(), np.diag([1e4] + [1e-2] * 5))
    f.u_prev = fl.u_m[0]
    um, ym = list(fl.u_m), list(fl.y_m)
    n = len(um)
    c0 = time.process_time()
    for k in range(1, n):
        f.step(um[k], ym[k], 0.01)
    return (time.process_time() - c0) / (n - 1) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    fl = sa.sample(sa.table1_params(seed=1))
    prof = load_profile("citation")
    best_f = {"ukf": np.inf, "rts": np.inf}
    best_p = np.inf
    for _ in range(a.repeat):
        for m in best_f:
            best_f[m] = min(best_f[m], filter_pass(fl, m))
        best_p = min(best_p, drive(fl, prof.pipelines["airdata"], prof).cpu_us_per_step)
    mix = (40 * best_f["ukf"] + 30 * best_f["rts"]) / 70  # Table 1: 30 of 70 s flagged
    print(f"| step | us (best of {a.repeat}) |")
    print("|---|---|")
    print(f"| filter step, UKF update (47)-(49) | {best_f['ukf']:.0f} |")
    print(f"| filter step, RTS-UKF update (40)-(46) | {best_f['rts']:.0f} |")
    print(f"| whole pipeline step (Table 1 mix) | {best_p:.0f} |")
    print(f"\nfilter mean over the Table 1 mix ~{mix:.0f} us; at 100 Hz the pipeline uses "
          f"{best_p * 100 / 1e6 * 100:.1f} % of a core")


if __name__ == "__main__":
    main()
