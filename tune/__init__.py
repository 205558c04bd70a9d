"""``python -m tune``: evaluation, benchmarks, paper reproduction and automatic gain search for
the controllers of :mod:`wmr_gym`."""
