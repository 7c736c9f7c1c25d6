"""Optuna's samplers behind AquaBot's Optimizer trait (crates/optim/src/optuna.rs).

One JSON request per line on stdin, one JSON reply per line on stdout. A request holds the search
space, every COMPLETE trial of the study (params, value, success), the sampler's name and a seed
derived from the trial number; the reply holds the next params. Each request builds a fresh
in-memory study from the history, so a suggestion depends only on the stored history and the
seed, as AquaBot's own optimisers do.
"""
import json
import sys
import warnings

import optuna

optuna.logging.set_verbosity(optuna.logging.ERROR)
warnings.filterwarnings("ignore")


# A constrained sampler sees each trial's constraint "failed" (Optuna 5's `Trial.set_constraint`,
# stored as this system attribute): feasible when <= 0, so a failed episode is infeasible.
CONSTRAINT_ATTR = "constraints:failed"


def sampler_for(name, seed):
    # TPE with the constraint is not offered: its split already puts the 60 s failures among the
    # worst, so it suggests exactly what TPE does (measured).
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    if name in ("gp", "gp_constrained"):
        return optuna.samplers.GPSampler(seed=seed)
    if name == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed)
    raise ValueError(f"unknown sampler {name!r}")


def suggest(req):
    space = {p["name"]: (p["low"], p["high"]) for p in req["space"]}
    dist = {n: optuna.distributions.FloatDistribution(lo, hi) for n, (lo, hi) in space.items()}
    constrained = req["sampler"].endswith("_constrained")
    study = optuna.create_study(direction="minimize", sampler=sampler_for(req["sampler"], req["seed"]))
    for t in req["trials"]:
        params = {n: t["params"][n] for n in space if n in t["params"]}
        if len(params) != len(space):
            continue
        # A trial run outside today's box keeps a distribution widened to hold it.
        dists = {
            n: optuna.distributions.FloatDistribution(min(space[n][0], v), max(space[n][1], v))
            for n, v in params.items()
        }
        study.add_trial(
            optuna.trial.create_trial(
                params=params,
                distributions=dists,
                value=t["value"],
                system_attrs={CONSTRAINT_ATTR: 0.0 if t["success"] else 1.0} if constrained else {},
            )
        )
    trial = study.ask(dist)
    return {"params": trial.params}


def main():
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            reply = suggest(json.loads(line))
        except Exception as e:  # the caller reports it as the optimiser's error
            reply = {"error": f"{type(e).__name__}: {e}"}
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
