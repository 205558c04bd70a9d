"""``python -m tune perf``'s measurements: the kernel (:mod:`.kernel`), the Gymnasium and SB3
environments (:mod:`.envs`) and the Dask and Ray executors (:mod:`.executors`)."""
