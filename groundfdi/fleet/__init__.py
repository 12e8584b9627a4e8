"""``groundfdi fleet``: check, calibrate and sweep over many logs on Dask (``dask.distributed``).

One task per log runs the very function the single-process command runs (``check.check_replay``,
a calibrator's per-log statistics); the client gathers, pools and writes. ``tasks`` and
``store`` hold what runs on the workers and the output's rows; ``engine`` is the only module
that imports Dask (the ``fleet`` extra), and nothing outside this package imports ``fleet``
but the command line.
"""
