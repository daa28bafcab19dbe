"""Many runs: sweeps and their executors, tuning, the benchmark, validation, the reproduction.

- `sweep`, `executors`: many scenarios, batched, in-process, on a pool or on dask;
- `tuning`: the rule behind the ``tuned`` gain sets;
- `bench`: the controller x trajectory x arm matrix;
- `validation`: MuJoCo against the bond-graph reference;
- `reproduce`: the paper's cases, the analysis of the difference and the report.
"""
