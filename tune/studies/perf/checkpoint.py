"""The search checkpoint's cost per generation, at generation 100, 1,000 and 5,000 of a search:
``python -m tune.studies.perf.checkpoint [--optimizer NAME] [--popsize N] [--repeats N]``.

A synthetic search: one real evaluation of the paper's gains (so the best candidate carries
every metric a search records) is told again and again with fresh random costs, so that no
rollout runs and a 5,000-generation state takes seconds to build. At each generation G the
state is brought to G - 1 and checkpointed once untimed (the checkpoint of a search resumed
there), then ``repeats`` generations are recorded and their :func:`save_checkpoint` calls timed;
the median is printed, in ms. It uses only interfaces every checkpoint format has had
(``new_state``, ``record``, ``save_checkpoint``), so the same script measures an earlier source
tree: ``PYTHONPATH=TREE/src:TREE python TREE/tune/studies/perf/checkpoint.py`` (copy it there).
``--resume`` also times loading a checkpoint written after each of 5,000 generations (this
format only: the earlier one took minutes to write that way).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

GENERATIONS = (100, 1000, 5000)


def _synthetic(optimizer: str, popsize: int, generations: int):
    """A synthetic search's config, state and a function that records one more generation."""
    from tune.search.loop import record
    from tune.search.objective import Evaluation
    from tune.search.settings import SearchConfig
    from tune.search.state import new_state
    from wmr_gym.controllers import gains_class

    config = SearchConfig(
        "backstepping",
        optimizer=optimizer,
        scenarios=("paper-origin",),
        popsize=popsize,
        budget=generations * popsize,
    )
    objective = config.objective()
    state = new_state(config, objective)
    one = objective.evaluate_gains(gains_class("backstepping").paper().to_array()[None, :])
    rng = np.random.default_rng(0)

    def generation() -> None:
        x = state.optimizer.ask()
        n = len(x)
        cost = rng.uniform(0.1, 10.0, n)
        ev = Evaluation(
            gains=objective.gains(x),
            cost=cost,
            scenario_cost=cost[:, None].copy(),
            metrics={k: np.repeat(v, n, axis=0) for k, v in one.metrics.items()},
            objectives=np.column_stack([cost / 2, cost / 2]),
        )
        record(state, x, ev)
        state.elapsed_s += 0.01
        state.history[-1]["wall_time_s"] = state.elapsed_s

    return config, state, generation


def checkpoint_cost_ms(
    optimizer: str = "cmaes",
    popsize: int = 10,
    generations: tuple[int, ...] = GENERATIONS,
    repeats: int = 7,
) -> dict[int, tuple[float, float]]:
    """``{G: (median, max) ms of save_checkpoint at generations G .. G + repeats - 1}`` of one
    synthetic backstepping search on paper-origin (see the module docstring)."""
    from tune.search.checkpoint import save_checkpoint

    config, state, generation = _synthetic(optimizer, popsize, max(generations) + repeats)
    costs = {}
    with tempfile.TemporaryDirectory() as out:
        for g in sorted(generations):
            while state.generation < g - 1:
                generation()
            save_checkpoint(out, config, state)
            times = []
            for _ in range(repeats):
                generation()
                t0 = time.perf_counter()
                save_checkpoint(out, config, state)
                times.append(time.perf_counter() - t0)
            costs[g] = (1e3 * statistics.median(times), 1e3 * max(times))
    return costs


def resume_cost_s(optimizer: str = "cmaes", popsize: int = 10, generations: int = 5000):
    """``(seconds, bytes)``: the time :func:`load_checkpoint` takes on the checkpoint of a
    synthetic search written after each of its ``generations`` generations, and its size."""
    from tune.search.checkpoint import checkpoint_path, load_checkpoint, save_checkpoint

    config, state, generation = _synthetic(optimizer, popsize, generations)
    with tempfile.TemporaryDirectory() as out:
        while state.generation < generations:
            generation()
            save_checkpoint(out, config, state)
        t0 = time.perf_counter()
        load_checkpoint(out, config)
        return time.perf_counter() - t0, checkpoint_path(out).stat().st_size


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--optimizer", default="cmaes")
    p.add_argument("--popsize", type=int, default=10)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument(
        "--resume",
        action="store_true",
        help="also time loading the checkpoint written after every one of 5,000 generations",
    )
    args = p.parse_args(argv)
    costs = checkpoint_cost_ms(args.optimizer, args.popsize, repeats=args.repeats)
    print(f"checkpoint cost per generation ({args.optimizer}, popsize {args.popsize}):")
    for g, (median, worst) in costs.items():
        print(f"  generation {g:>5}: {median:8.2f} ms (max {worst:.2f} ms)")
    if args.resume:
        seconds, size = resume_cost_s(args.optimizer, args.popsize, max(GENERATIONS))
        print(f"resuming at generation {max(GENERATIONS)}: {seconds:.2f} s ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
