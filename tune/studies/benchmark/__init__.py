"""The benchmark (``python -m tune benchmark``): tuned vs hand-tuned vs learned control vs the
optimal bound.

- :mod:`.plan`: what is run (rows, scenario columns, budgets of the full and the quick version);
- :mod:`.rows`: where each row's controller comes from (the paper, pole placement, searches,
  the NSGA-II knee, robust tuning, the committed RL policies, the bound);
- :mod:`.scoring`: every row on every column, by one evaluation path per kind of controller;
- :mod:`.tables`: ``benchmark.csv`` and ``benchmark.md``;
- :mod:`.figures`: ``figures/benchmark/*.png``;
- :mod:`.run`: the whole run, from the rows to the files.
"""
