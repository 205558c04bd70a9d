"""Studies: what the commands run beyond one search, each a function that writes its report.

- :mod:`.main_job`: the main job (``python -m tune``);
- :mod:`.benchmark`: tuned, hand-tuned and learned control against the optimal bound;
- :mod:`.robustness`: robust, nominal and paper gains on held-out realistic variants;
- :mod:`.reproduce`: the paper's experiments in this model;
- :mod:`.optimizers`: the optimisers at equal budget over seeds;
- :mod:`.bounds`: the cache of optimal open-loop bounds;
- :mod:`.perf`: throughput of the kernel, the environments and the executors.

Add a study here: a module whose function takes its output folder and sizes and returns what it
wrote; its command in :mod:`tune.commands` parses, probes the outputs and prints.
"""
