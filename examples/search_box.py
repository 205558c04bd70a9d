"""Does a wider search box lower the main job's costs? The main job's four searches (both
controllers, on both paper scenarios and on paper-origin alone, seed 0, the main job's budgets),
each with the default box, with k2 up to 3000, and with k1-k3 up to 3000. Prints one line per
search: the best cost and the gains left at their box's edge."""

import tune

BOXES = {
    "default": None,
    "k2 to 3000": {"k2": (0.1, 3000.0)},
    "k1-k3 to 3000": {k: (0.1, 3000.0) for k in ("k1", "k2", "k3")},
}
SEARCHES = ((("paper-origin", "paper-offset"), 2000), (("paper-origin",), 1500))

for controller in ("backstepping", "pid"):
    for scenarios, budget in SEARCHES:
        for label, bounds in BOXES.items():
            result = tune.run(list(scenarios), controller=controller, budget=budget, bounds=bounds)
            edges = ", ".join(f"{e['gain']} {e['edge']}" for e in result.summary["at_bounds"])
            print(
                f"{controller:12s} {'+'.join(scenarios):26s} {label:14s} "
                f"cost {result.summary['best']['metrics']['cost']:.6g}  at the edge: {edges or '-'}"
            )
