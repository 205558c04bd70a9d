"""The gain search, one module per piece:

- :mod:`.settings`: :class:`~.settings.SearchConfig`, everything that determines a search, and
  its one validation; the defaults and work caps;
- :mod:`.objective`: candidates in normalised log-gain coordinates to costs, by one batched
  rollout per generation;
- :mod:`.optimizers`: CMA-ES, GA, NSGA-II and random search behind one ask/tell interface (add
  an optimiser here);
- :mod:`.state`, :mod:`.loop`, :mod:`.checkpoint`, :mod:`.outputs`: a search's state, its loop
  (:func:`~.loop.run_search`), its data-only checkpoint and the files it writes;
- :mod:`.executors`: where a batch runs (here, Dask, Ray);
- :mod:`.sweep_spec`, :mod:`.sweep`: grids of whole searches;
- :mod:`.held_out`: held-out statistics and robust tuning's scoring;
- :mod:`.pareto`: non-dominated fronts and their knee.
"""
