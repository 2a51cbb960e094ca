"""Everything the report says about the thesis: its published figures, our numbers beside them, its
Table 5.1 on our data, and its chapter-5 conclusions checked against our numbers.

``PUBLISHED`` holds the thesis's own numbers (Table 5.1 and the captions of Figs. 5.3-5.11), not
ours: the report prints them beside our measurements and the ratio ours / thesis. ``val_loss`` is the
lowest validation loss quoted in the text (sections 5.2-5.6) or, where the text gives none, Table 5.1
or the author's code's logs; ``mu`` / ``sigma`` are test errors in normalised units. Cells are matched
to the thesis's experiments by name (the cells of the ``thesis`` suite).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from walkbench.harness.spec import RunSpec
from walkbench.simulation.vocabulary import TARGETS

from . import ranking
from .aggregate import CellRow, finished
from .tables import DASH, Table, fmt


@dataclass(frozen=True)
class Published:
    """One experiment's figures as the thesis publishes them; ``mu``/``sigma`` per target it estimates."""

    figure: str
    val_loss: float
    mu: dict[str, float]
    sigma: dict[str, float]
    val_trials: tuple[float, ...] = ()


def _both(
    figure: str,
    val_loss: float,
    mu: tuple[float, float],
    sigma: tuple[float, float],
    val_trials: tuple[float, ...] = (),
) -> Published:
    """An experiment on both targets; ``mu`` and ``sigma`` in TARGETS' order."""
    return Published(figure, val_loss, dict(zip(TARGETS, mu)), dict(zip(TARGETS, sigma)), val_trials)


_SLOPE, _COMPLIANCE = TARGETS

#: cell name in the ``thesis`` suite -> published figures (mu, sigma pairs in TARGETS' order).
PUBLISHED: dict[str, Published] = {
    "shared": _both("5.3", 0.0481, (0.006, -0.001), (0.084, 0.113), (0.0453, 0.0482, 0.0509)),
    "separate_slope": Published("5.5", 0.015, {_SLOPE: -0.002}, {_SLOPE: 0.072}, (0.0169, 0.0177, 0.0159)),
    "separate_compliance": Published(
        "5.4", 0.031, {_COMPLIANCE: 0.027}, {_COMPLIANCE: 0.118}, (0.0314, 0.0329, 0.0320)
    ),
    "half_width": _both("5.6", 0.053, (0.008, -0.020), (0.094, 0.124)),
    "window[window=15]": _both("5.7", 0.057, (0.001, -0.009), (0.144, 0.235)),
    "window[window=7]": _both("5.8", 0.080, (0.016, 0.025), (0.151, 0.242)),
    "window[window=3]": _both("5.9", 0.17, (-0.131, 0.161), (0.334, 0.406)),
    "state_only": _both("5.10", 0.111, (0.00178, -0.005), (0.120, 0.152)),
    "forces_only": _both("5.11", 0.100, (0.028, -0.014), (0.146, 0.140)),
}

#: The mean-label baseline's validation loss in the thesis (section 5.2.1), summed over both targets.
MEAN_BASELINE_VAL_LOSS = 1.892

#: The thesis's network; its ablations vary one of the spec's defaults at a time.
NETWORK = "lstm"
#: The spec of the thesis's network at the defaults its ablations start from.
SPEC = RunSpec(estimator=NETWORK)
_VARIED = ("window", "width", "features", "targets")


def ablation(rows: list[CellRow], varied: str) -> list[CellRow]:
    """The finished cells of the thesis's network at the spec's defaults except for ``varied``."""
    return [
        r
        for r in rows
        if r.ok
        and r.estimator == NETWORK
        and r.params in ("", "{}")  # a cell with a training protocol of its own is another experiment
        and (r.label_source or SPEC.label_source)
        == SPEC.label_source  # a cell on the stance foot's labels is another experiment
        and not r.dataset  # so is a cell on other walks
        and all(getattr(r, k) == getattr(SPEC, k) for k in _VARIED if k != varied)
    ]


def comparison_table(rows: list[CellRow]) -> Table | None:
    """Our lowest validation loss and test σ beside the thesis's, with the ratios; None when no cell
    is named as one of the thesis's experiments."""
    by_name = finished(rows)
    present = [name for name in PUBLISHED if name in by_name]
    if not present:
        return None
    header = ["cell (thesis figure)", "val loss ours", "thesis", "ratio"]
    for target in TARGETS:
        header += [f"{target} σ ours", "thesis", "ratio"]
    body = []
    for name in present:
        ours, ref = by_name[name], PUBLISHED[name]
        line = [
            f"{name} (Fig. {ref.figure})",
            fmt(ours.val_min),
            fmt(ref.val_loss),
            fmt(ours.val_min / ref.val_loss, 2),
        ]
        for target in TARGETS:
            errors = ours.errors.get(target)
            if target in ref.sigma and errors:
                line += [fmt(errors.std), fmt(ref.sigma[target]), fmt(errors.std / ref.sigma[target], 2)]
            else:
                line += [DASH] * 3
        body.append(line)
    return header, body


def observability_table(rows: list[CellRow]) -> Table | None:
    """Each thesis cell's test σ split by whether the window's label could be sensed at its last
    sample (seen / unseen) and the share unseen, per target; None when no thesis cell has them."""
    by_name = finished(rows)
    present = [n for n in PUBLISHED if n in by_name and _has_observability(by_name[n])]
    if not present:
        return None
    header = ["cell (thesis figure)"]
    for target in TARGETS:
        header += [f"{target} σ", "σ seen", "σ unseen", "share unseen"]
    body = []
    for name in present:
        line = [f"{name} (Fig. {PUBLISHED[name].figure})"]
        for target in TARGETS:
            e = by_name[name].errors.get(target)
            line += [fmt(e.std), fmt(e.std_seen), fmt(e.std_unseen), fmt(e.share_unseen, 3)] if e else [DASH] * 4
        body.append(line)
    return header, body


def _has_observability(row: CellRow) -> bool:
    return any(math.isfinite(e.share_unseen) for e in row.errors.values())


def unseen_share_of_gap(sigma: float, sigma_seen: float, thesis_sigma: float) -> float:
    """The fraction of the gap between our σ and the thesis's that the unseen windows carry: had they
    the seen windows' error, σ would be ``sigma_seen``; (σ − σ seen) / (σ − thesis σ). NaN when ours
    is not above the thesis's (there is no gap)."""
    gap = sigma - thesis_sigma
    return (sigma - sigma_seen) / gap if gap > 0 else math.nan


#: The thesis cell whose σ the unseen windows are set against (Fig. 5.3, the network at window 30).
GAP_CELL = "shared"


def unseen_findings(rows: list[CellRow]) -> list[str]:
    """Per target of the thesis's network at window 30: how much of our σ's gap to the thesis's the
    windows whose label could not be sensed carry."""
    row = finished(rows).get(GAP_CELL)
    if row is None:
        return []
    out = []
    for target, thesis_sigma in PUBLISHED[GAP_CELL].sigma.items():
        e = row.errors.get(target)
        if e is None or not (math.isfinite(e.std_seen) and math.isfinite(e.share_unseen)):
            continue
        unseen = f"the {100 * e.share_unseen:.2g} % of test windows whose label was unseen (σ {e.std_unseen:.3f})"
        share = unseen_share_of_gap(e.std, e.std_seen, thesis_sigma)
        if math.isfinite(share):
            out.append(
                f"{target}: if {unseen} had the seen windows' error, σ would be {e.std_seen:.3f} instead of "
                f"{e.std:.3f}: {share:.0%} of the gap to the thesis's {thesis_sigma:.3f}."
            )
        else:
            out.append(
                f"{target}: σ {e.std:.3f} is not above the thesis's {thesis_sigma:.3f}, so there is no gap for "
                f"{unseen} to carry (σ seen {e.std_seen:.3f})."
            )
    return out


#: The cell of the thesis suite that trains the network on the stance foot's labels.
STANCE_CELL = "stance_label"


def stance_findings(rows: list[CellRow]) -> list[str]:
    """Per target: the network on the stance foot's labels against the same network on the hip's
    (the ``GAP_CELL``), overall and far from a boundary: how far its σ falls from the hip-label σ
    toward the hip-label σ far from a boundary (the σ the hypothesis says an always-sensed label
    would reach). Its own σ is measured against its own labels."""
    by_name = finished(rows)
    hip, stance = by_name.get(GAP_CELL), by_name.get(STANCE_CELL)
    if hip is None or stance is None:
        return []
    out = []
    for target in TARGETS:
        h, st = hip.errors.get(target), stance.errors.get(target)
        if h is None or st is None or not all(math.isfinite(v) for v in (h.std, h.std_far, st.std)):
            continue
        room = h.std - h.std_far
        moved = f"{(h.std - st.std) / room:.0%} of the way" if room > 0 else "(no room: σ far is not below σ)"
        out.append(
            f"{target}, labels from the stance foot's segment: σ {st.std:.3f} (far from a boundary "
            f"{st.std_far:.3f}) against {h.std:.3f} with the hip's labels (far {h.std_far:.3f}): it moves "
            f"{moved} from the hip-label σ toward the hip-label σ far from a boundary."
        )
    return out


#: Table 5.1's rows: its label -> the cell of the thesis suite.
_TABLE_5_1 = {"Slope": "separate_slope", "Compliance": "separate_compliance", "Shared": "shared"}


def _sigma(row: CellRow, target: str) -> float:
    return row.errors[target].std


def below_thesis_findings(rows: list[CellRow]) -> list[str]:
    """Whether any estimator compared at the thesis's window is below the thesis's σ on both targets
    (Fig. 5.3: the shared network), on all our test windows."""
    table = ranking.comparable(rows)
    order = ranking.ranked(table, SPEC.window)
    if not order:
        return []
    published = PUBLISHED["shared"].sigma
    wanted = " / ".join(f"{published[t]:.3f}" for t in TARGETS)
    below = [r for r in order if all(r.errors[t].std < published[t] for t in TARGETS)]
    if below:
        listed = "; ".join(f"{r.entry} ({' / '.join(f'{r.errors[t].std:.3f}' for t in TARGETS)})" for r in below)
        return [f"Below the thesis's σ ({wanted}) on both targets at window {SPEC.window}: {listed}."]
    closest = {t: min(order, key=lambda r: _sigma(r, t)) for t in TARGETS}
    parts = "; ".join(f"{t} {closest[t].errors[t].std:.3f} ({closest[t].entry})" for t in TARGETS)
    return [
        f"No estimator is below the thesis's σ ({wanted}) on both targets at window {SPEC.window}; "
        f"the lowest σ a target: {parts}."
    ]


def table_5_1(rows: list[CellRow], with_thesis: bool = True) -> Table | None:
    """Table 5.1 on our data: each trial's validation loss for the shared and the separate networks,
    and the separate ones summed; the thesis's trials in a last column unless ``with_thesis`` is off.
    None unless the three cells finished."""
    by_name = finished(rows)
    if not all(n in by_name for n in _TABLE_5_1.values()):
        return None
    trials = max(len(by_name[n].val_trials) for n in _TABLE_5_1.values())
    header = ["test"] + [f"trial {k + 1}" for k in range(trials)] + ["thesis trials"]
    body = []

    def line(label: str, ours: list[float], theirs: list[float]) -> list[str]:
        return [label] + [fmt(v) for v in ours] + [DASH] * (trials - len(ours)) + [", ".join(fmt(v) for v in theirs)]

    for label, name in _TABLE_5_1.items():
        body.append(line(label, list(by_name[name].val_trials), list(PUBLISHED[name].val_trials)))
    first, second = _TABLE_5_1["Slope"], _TABLE_5_1["Compliance"]
    summed = [a + b for a, b in zip(by_name[first].val_trials, by_name[second].val_trials)]
    published = [a + b for a, b in zip(PUBLISHED[first].val_trials, PUBLISHED[second].val_trials)]
    body.append(line("Slope + Compliance", summed, published))
    if not with_thesis:
        return header[:-1], [row[:-1] for row in body]
    return header, body


def _verdict(holds: bool) -> str:
    return "holds" if holds else "does not hold"


def findings(rows: list[CellRow]) -> list[str]:
    """The thesis's conclusions, each checked against our numbers (section 5.7). Its sentences name
    the two targets, as the thesis does."""
    ok = finished(rows)
    out = []
    slope, compliance = TARGETS

    def sigma(name: str, target: str) -> float | None:
        errors = ok[name].errors.get(target) if name in ok else None
        return errors.std if errors else None

    def known(name: str, target: str) -> float:
        value = sigma(name, target)
        if value is None:  # a thesis cell run on the other target only: there is no conclusion to check
            raise ValueError(f"cell {name!r} has no {target} errors to set beside the thesis's conclusions")
        return value

    windows = sorted(ablation(rows, "window"), key=lambda r: r.window or 0)
    if len({r.window for r in windows}) >= 2:
        for target in TARGETS:
            series = [(r.window, r.errors[target].std) for r in windows if r.errors.get(target)]
            monotone = all(b[1] <= a[1] for a, b in zip(series, series[1:]))
            out.append(
                f"Longer windows estimate {target} better: {_verdict(monotone)} "
                f"(σ by window: {', '.join(f'{w}: {s:.3f}' for w, s in series)})."
            )
    if "shared" in ok and "half_width" in ok:
        worse = all((sigma("half_width", t) or 0) >= (sigma("shared", t) or 0) for t in TARGETS)
        out.append(
            f"Half width is worse: {_verdict(worse)} (σ "
            + ", ".join(f"{t} {known('half_width', t):.3f} vs {known('shared', t):.3f}" for t in TARGETS)
            + f"; val loss {ok['half_width'].val_min:.4f} vs {ok['shared'].val_min:.4f})."
        )
    if "state_only" in ok and "forces_only" in ok:
        s_state, s_forces = known("state_only", slope), known("forces_only", slope)
        c_state, c_forces = known("state_only", compliance), known("forces_only", compliance)
        out.append(
            f"State features carry {slope} better than foot forces: {_verdict(s_state < s_forces)} "
            f"({slope} σ {s_state:.3f} from state vs {s_forces:.3f} from forces)."
        )
        out.append(
            f"Foot forces carry {compliance} better than state: {_verdict(c_forces < c_state)} "
            f"({compliance} σ {c_forces:.3f} from forces vs {c_state:.3f} from state)."
        )
        if "shared" in ok:
            better = all(known("shared", t) < min(known("state_only", t), known("forces_only", t)) for t in TARGETS)
            out.append(
                f"All features beat either group alone: {_verdict(better)} ("
                + ", ".join(f"{t} σ {known('shared', t):.3f}" for t in TARGETS)
                + " with all features)."
            )
    if all(n in ok for n in ("shared", "separate_slope", "separate_compliance")):
        ratios = [known("shared", t) / known(f"separate_{t}", t) for t in TARGETS]
        about = all(r <= 1.15 for r in ratios)
        out.append(
            f"A shared network does about as well as separate ones (within 15 %): {_verdict(about)} "
            "(σ shared / separate: " + ", ".join(f"{t} {r:.2f}" for t, r in zip(TARGETS, ratios)) + ")."
        )
    return out
