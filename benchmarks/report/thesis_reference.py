"""The thesis's published figures for each experiment of its chapter 5, for side-by-side reports.

These are the thesis's numbers (Table 5.1 and the captions of Figs. 5.3-5.11), not ours: the report
prints them beside our measurements and the ratio ours / thesis. ``val_loss`` is the lowest
validation loss quoted in the text (sections 5.2-5.6) or, where the text gives none, Table 5.1 or
the author's code's logs (NOTES-simulation.md); ``mu`` / ``sigma`` are test errors in normalised units.
"""

from __future__ import annotations

#: cell name in the ``thesis`` suite -> published figures.
THESIS = {
    "shared": {
        "figure": "5.3",
        "val_loss": 0.0481,
        "val_trials": (0.0453, 0.0482, 0.0509),
        "slope": {"mu": 0.006, "sigma": 0.084},
        "compliance": {"mu": -0.001, "sigma": 0.113},
    },
    "separate_slope": {
        "figure": "5.5",
        "val_loss": 0.015,
        "val_trials": (0.0169, 0.0177, 0.0159),
        "slope": {"mu": -0.002, "sigma": 0.072},
    },
    "separate_compliance": {
        "figure": "5.4",
        "val_loss": 0.031,
        "val_trials": (0.0314, 0.0329, 0.0320),
        "compliance": {"mu": 0.027, "sigma": 0.118},
    },
    "half_width": {
        "figure": "5.6",
        "val_loss": 0.053,
        "slope": {"mu": 0.008, "sigma": 0.094},
        "compliance": {"mu": -0.020, "sigma": 0.124},
    },
    "window[window=15]": {
        "figure": "5.7",
        "val_loss": 0.057,
        "slope": {"mu": 0.001, "sigma": 0.144},
        "compliance": {"mu": -0.009, "sigma": 0.235},
    },
    "window[window=7]": {
        "figure": "5.8",
        "val_loss": 0.080,
        "slope": {"mu": 0.016, "sigma": 0.151},
        "compliance": {"mu": 0.025, "sigma": 0.242},
    },
    "window[window=3]": {
        "figure": "5.9",
        "val_loss": 0.17,
        "slope": {"mu": -0.131, "sigma": 0.334},
        "compliance": {"mu": 0.161, "sigma": 0.406},
    },
    "state_only": {
        "figure": "5.10",
        "val_loss": 0.111,
        "slope": {"mu": 0.00178, "sigma": 0.120},
        "compliance": {"mu": -0.005, "sigma": 0.152},
    },
    "forces_only": {
        "figure": "5.11",
        "val_loss": 0.100,
        "slope": {"mu": 0.028, "sigma": 0.146},
        "compliance": {"mu": -0.014, "sigma": 0.140},
    },
}

#: The mean-label baseline's validation loss in the thesis (section 5.2.1), summed over both targets.
MEAN_BASELINE_VAL_LOSS = 1.892
