"""A lone robot on the structured planner's lanes in the complex map, WT and PT, the paper's
five RRT* seeds: is Table I's SP WT gap to the paper there without any other robot?

    python docs/results/solo_sp_check.py
"""

import warnings

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import run_scenario

warnings.simplefilter("ignore")
for mode in ("wt", "pt"):
    vals = []
    for seed in (0, 31, 227, 252, 805):
        sc = load_scenario("complex_solo").replace(mode=mode, planner="sp", seed=seed)
        m = run_scenario(sc, None, progress=False)
        vals.append(m.ppd_magics)
    mean = round(float(np.mean(vals)), 3)
    print(mode, "solo SP PPD (magics) per seed", np.round(vals, 3), "mean", mean)
