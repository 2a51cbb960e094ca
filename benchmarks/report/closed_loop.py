"""The closed loop as the report shows it: falls, speed and the belief's error on each ground for
each walker, and the estimators ranked by the falls they prevent.

Reads a suite folder's ``closed_loop.parquet`` (``walkbench.harness.loop_runner``; one row a walk).
A walker is a controller with, for ``estimated``, its estimator and training. Falls prevented are
paired: walk k of a ground is the same ground for every walker, so an estimator's falls prevented
on a ground are blind's falls there less its own, on the same walks; its share of the oracle's is
that over the oracle's. The offline side of the ranking is the same models' own test σ and
detection delay (the cells' runs, on the training distribution's test walks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from walkbench.harness.loop_metrics import falls_per_km, wilson
from walkbench.harness.loop_runner import LOOP_TABLE
from walkbench.harness.loop_spec import DAGGER
from walkbench.simulation.vocabulary import TARGETS

from . import online
from .aggregate import CellDocument, CellRow
from .tables import DASH, Table

#: The grounds the goal is judged on (by slope range, on the default stiffness).
GOAL_SLOPES = (12.0, 15.0)
#: The estimated controller must come within this many percentage points of the oracle's fall rate.
GOAL_POINTS = 10.0


@dataclass(frozen=True)
class WalkerStats:
    """One walker on one ground: ``falls`` of ``walks`` (with the rate's Wilson interval), falls per
    km, mean speed and distance, stalls, the belief's mean error σ and clips, update p50 / p99."""

    falls: int
    walks: int
    rate_ci: tuple[float, float]
    per_km: float
    speed: float
    distance: float
    stalled: int
    belief_slope: float
    belief_kp: float
    clips: int
    p50_us: float
    p99_us: float

    @property
    def rate(self) -> float:
        return self.falls / self.walks if self.walks else math.nan


@dataclass(frozen=True)
class Loop:
    """The loop's table read: grounds (suite order), walkers (blind, oracle, then the estimators),
    each walker's stats by ground, and the walks themselves."""

    grounds: list[str]
    slopes: dict[str, float]
    soft: dict[str, bool]
    walkers: list[tuple[str, str, str]]  # (controller, estimator, training)
    stats: dict[tuple[tuple[str, str, str], str], WalkerStats]
    walks: pd.DataFrame


#: The columns that name a walker, in the order of its tuple.
WALKER_COLUMNS = ["controller", "estimator", "training"]


def read(folder: str | Path) -> Loop | None:
    """The loop of a suite folder (None: it walked none)."""
    path = Path(folder) / LOOP_TABLE
    if not path.is_file():
        return None
    walks = pd.read_parquet(path)
    if walks.empty:
        return None
    grounds = list(dict.fromkeys(walks["terrain"]))
    first = walks.drop_duplicates("terrain").set_index("terrain")
    keys = walks[WALKER_COLUMNS].astype(str)
    walkers = list(dict.fromkeys(map(tuple, keys.to_numpy().tolist())))
    order = {"blind": 0, "oracle": 1, "estimated": 2}
    walkers.sort(key=lambda w: order.get(w[0], 3))
    stats = {}
    for (controller, estimator, training, terrain), part in walks.groupby([*WALKER_COLUMNS, "terrain"], sort=False):
        stats[((controller, estimator, training), terrain)] = _stats(part)
    return Loop(
        grounds=grounds,
        slopes={g: float(first.loc[g, "slope_max"]) for g in grounds},
        soft={g: float(first.loc[g, "stiffness_hi"]) <= 1000.0 for g in grounds},
        walkers=walkers,
        stats=stats,
        walks=walks,
    )


def _stats(part: pd.DataFrame) -> WalkerStats:
    falls, walks = int(part["fell"].sum()), len(part)
    return WalkerStats(
        falls=falls,
        walks=walks,
        rate_ci=wilson(falls, walks),
        per_km=falls_per_km(falls, float(part["distance_m"].clip(lower=0).sum())),
        speed=float(part["speed_mps"].mean()),
        distance=float(part["distance_m"].mean()),
        stalled=int(part["stalled"].sum()),
        belief_slope=float(part["belief_sigma_slope"].mean()),
        belief_kp=float(part["belief_sigma_kp"].mean()),
        clips=int(part["clips"].sum()),
        p50_us=float(part["update_p50_us"].median()),
        p99_us=float(part["update_p99_us"].max()),
    )


def walker_name(walker: tuple[str, str, str]) -> str:
    controller, estimator, training = walker
    return f"{estimator} ({training})" if controller == "estimated" else controller


def _number(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if np.isfinite(value) else DASH


def falls_table(loop: Loop) -> Table:
    """Falls of each walker on each ground, with the rate's 95 % Wilson interval, and falls per km."""
    header = ["walker", *(f"{g}: falls [95 % CI]" for g in loop.grounds), *(f"{g}: /km" for g in loop.grounds)]
    body = []
    for walker in loop.walkers:
        cells = [walker_name(walker)]
        found = [loop.stats.get((walker, g)) for g in loop.grounds]
        for s in found:
            cells.append(f"{s.falls}/{s.walks} [{100 * s.rate_ci[0]:.0f}–{100 * s.rate_ci[1]:.0f} %]" if s else DASH)
        cells += [_number(s.per_km, 2) if s else DASH for s in found]
        body.append(cells)
    return header, body


def gait_table(loop: Loop) -> Table:
    """Mean speed and stalls of each walker on each ground, the belief's error σ and clips, and the
    estimator's update latency."""
    header = ["walker", *(f"{g}: m/s (stalls)" for g in loop.grounds)]
    header += ["belief σ slope (deg)", "belief σ kp (N/m)", "clips", "update p50 / p99 (µs)"]
    body = []
    for walker in loop.walkers:
        found = [s for g in loop.grounds if (s := loop.stats.get((walker, g))) is not None]
        cells = [walker_name(walker)]
        for g in loop.grounds:
            s = loop.stats.get((walker, g))
            cells.append(f"{s.speed:.2f} ({s.stalled})" if s else DASH)
        slope = _finite(np.nanmean, [s.belief_slope for s in found])
        kp = _finite(np.nanmean, [s.belief_kp for s in found])
        p50 = _finite(np.nanmedian, [s.p50_us for s in found])
        p99 = _finite(np.nanmax, [s.p99_us for s in found])
        cells += [_number(slope, 2), _number(kp, 0), str(sum(s.clips for s in found))]
        cells.append(f"{p50:.0f} / {p99:.0f}" if np.isfinite(p50) else DASH)
        body.append(cells)
    return header, body


def _finite(reduce, values: list[float]) -> float:
    """``reduce`` of the finite ``values`` (NaN when there is none)."""
    finite = [v for v in values if np.isfinite(v)]
    return float(reduce(finite)) if finite else math.nan


@dataclass(frozen=True)
class Ranked:
    """An estimator (and training) ranked by falls in the loop, beside its offline numbers."""

    walker: tuple[str, str, str]
    falls: int  # on every ground together
    prevented: dict[str, int]  # by ground: blind's falls less its own, on the same walks
    oracle_share: float  # its falls prevented over the oracle's, every ground together
    offline_sigma: float  # mean normalised test σ over the targets (NaN: no such cell)
    delay_s: float  # median detection delay of the slope, in the mode it walked by (NaN: none)


def ranking(loop: Loop, rows: list[CellRow], docs: dict[str, CellDocument]) -> list[Ranked]:
    """The estimated walkers, fewest falls first (ties: the lower offline σ first)."""
    blind = _falls_by_ground(loop, ("blind", "", ""))
    oracle = _falls_by_ground(loop, ("oracle", "", ""))
    offline = _offline(loop, rows, docs)
    out = []
    for walker in (w for w in loop.walkers if w[0] == "estimated"):
        own = _falls_by_ground(loop, walker)
        prevented = {g: blind.get(g, 0) - own[g] for g in own}
        oracle_prevented = sum(blind.get(g, 0) - oracle.get(g, 0) for g in own)
        share = sum(prevented.values()) / oracle_prevented if oracle_prevented > 0 else math.nan
        sigma, delay = offline.get(walker, (math.nan, math.nan))
        out.append(Ranked(walker, sum(own.values()), prevented, share, sigma, delay))
    return sorted(out, key=lambda r: (r.falls, r.offline_sigma if np.isfinite(r.offline_sigma) else math.inf))


def _falls_by_ground(loop: Loop, walker: tuple[str, str, str]) -> dict[str, int]:
    return {g: s.falls for g in loop.grounds if (s := loop.stats.get((walker, g))) is not None}


def _offline(
    loop: Loop, rows: list[CellRow], docs: dict[str, CellDocument]
) -> dict[tuple[str, str, str], tuple[float, float]]:
    """Each estimated walker's offline test σ and slope detection delay, from the cell it walked by."""
    by_cell = {row.cell: row for row in rows if row.ok and row.cell in docs}
    walks = loop.walks[loop.walks["controller"] == "estimated"]
    out = {}
    for (estimator, training, cell), _ in walks.groupby(["estimator", "training", "cell"], sort=False):
        row = by_cell.get(str(cell))
        if row is not None and row.errors:
            sigma = float(np.mean([row.errors[t].std for t in TARGETS if t in row.errors]))
            out[("estimated", str(estimator), str(training))] = (sigma, _delay(docs[row.cell]))
    return out


def _delay(doc: CellDocument) -> float:
    found = online.modes(doc.metrics)
    chosen = next((m for m in found if m.mode == "stateful"), found[0] if found else None)
    delays = chosen.part.detection_delay_s.get("slope") if chosen else None
    median = delays.get("median") if delays else None
    return float(median) if median is not None else math.nan


def ranking_table(ranked: list[Ranked], loop: Loop) -> Table:
    header = ["rank", "estimator (training)", "falls, all grounds", *(f"prevented: {g}" for g in loop.grounds)]
    header += ["share of the oracle's", "offline σ (normalised)", "slope detection delay (s)"]
    body = []
    for k, r in enumerate(ranked, start=1):
        cells = [str(k), walker_name(r.walker), str(r.falls)]
        cells += [str(r.prevented.get(g, DASH)) for g in loop.grounds]
        share = f"{100 * r.oracle_share:.0f} %" if np.isfinite(r.oracle_share) else DASH
        cells += [share, _number(r.offline_sigma, 3), _number(r.delay_s, 2)]
        body.append(cells)
    return header, body


def findings(loop: Loop, ranked: list[Ranked]) -> list[str]:
    """Sentences computed from the loop's numbers: the goal on ±12° and ±15°, and whether the
    offline ranking predicts the closed-loop one."""
    out = []
    blind, oracle = ("blind", "", ""), ("oracle", "", "")
    goal = [g for g in loop.grounds if loop.slopes[g] in GOAL_SLOPES and not loop.soft[g]]
    for g in goal:
        b, o = loop.stats.get((blind, g)), loop.stats.get((oracle, g))
        if b is None or o is None:
            continue
        verdict = "at most half" if o.falls <= b.falls / 2 else "more than half"
        out.append(
            f"{g}: the oracle fell {o.falls}/{o.walks} where blind fell {b.falls}/{b.walks}: {verdict} of blind's."
        )
        best = min(
            (r for r in ranked if (r.walker, g) in loop.stats),
            key=lambda r: loop.stats[(r.walker, g)].falls,
            default=None,
        )
        if best is not None:
            s = loop.stats[(best.walker, g)]
            half = s.falls <= b.falls / 2
            points = 100 * (s.rate - o.rate)
            out.append(
                f"{g}: the best estimator, {walker_name(best.walker)}, fell {s.falls}/{s.walks}: "
                f"{'at most' if half else 'more than'} half of blind's, {points:.0f} percentage points above the "
                f"oracle ({'within' if points <= GOAL_POINTS else 'beyond'} {GOAL_POINTS:.0f})."
            )
    out += _dagger_rounds(loop, ranked)
    out += _offline_predicts(ranked)
    return out


def _dagger_rounds(loop: Loop, ranked: list[Ranked]) -> list[str]:
    """Each estimator trained on a DAgger round beside its other trainings: falls on every ground,
    and walk by walk against the one that fell least (the falls the round prevented and added)."""
    out = []
    for r in (r for r in ranked if r.walker[2] == DAGGER):
        others = sorted(
            (o for o in ranked if o.walker[1] == r.walker[1] and o.walker[2] != DAGGER), key=lambda o: o.falls
        )
        if others:
            beside = ", ".join(f"{o.falls} ({o.walker[2]})" for o in others)
            prevented, added = paired_falls(loop, others[0].walker, r.walker)
            out.append(
                f"One DAgger round: {r.walker[1]} fell {r.falls} times on every ground together after it, "
                f"against {beside}; walk by walk against {others[0].walker[2]}, it prevented {prevented} falls "
                f"and added {added} (two-sided sign test p {p_value(sign_test(prevented, added))})."
            )
    return out


def paired_falls(loop: Loop, before: tuple[str, str, str], after: tuple[str, str, str]) -> tuple[int, int]:
    """On the walks both walkers walked (the same ground, the same walk): those ``before`` fell on
    and ``after`` did not (prevented), and the other way round (added)."""
    a, b = _fell(loop, before).align(_fell(loop, after), join="inner")
    return int((a & ~b).sum()), int((~a & b).sum())


def _fell(loop: Loop, walker: tuple[str, str, str]) -> pd.Series:
    """Whether ``walker`` fell on each of its walks, by ground and walk."""
    walks = loop.walks
    mine = np.ones(len(walks), dtype=bool)
    for column, value in zip(WALKER_COLUMNS, walker):
        mine &= walks[column].astype(str).to_numpy() == value
    return walks[mine].set_index(["terrain", "walk"])["fell"].astype(bool)


def sign_test(prevented: int, added: int) -> float:
    """The exact two-sided sign test of ``prevented`` against ``added`` discordant walks (1.0: none)."""
    n = prevented + added
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(prevented, added) + 1)) / 2**n
    return min(1.0, 2 * tail)


def p_value(p: float) -> str:
    """``p`` as a report says it: two decimals, one significant digit under 0.01 (a p of 0.004 is
    not "0.00"), and a bound under 0.001."""
    if p < 0.001:
        return "< 0.001"
    return f"= {p:.1g}" if p < 0.01 else f"= {p:.2f}"


def _offline_predicts(ranked: list[Ranked]) -> list[str]:
    """Spearman's rank correlation of offline σ with falls in the loop, over the estimated walkers."""
    pairs = [(r.offline_sigma, r.falls) for r in ranked if np.isfinite(r.offline_sigma)]
    if len(pairs) < 3:
        return []
    sigma, falls = (pd.Series(v).rank() for v in zip(*pairs))
    rho = float(np.corrcoef(sigma, falls)[0, 1]) if sigma.std() > 0 and falls.std() > 0 else math.nan
    if not np.isfinite(rho):
        return ["The offline σ and the falls in the loop do not vary enough to rank against each other."]
    says = "does predict" if rho >= 0.7 else "predicts only loosely" if rho >= 0.3 else "does not predict"
    return [
        f"Across {len(pairs)} estimators the offline ranking (test σ) {says} the closed-loop one "
        f"(falls): Spearman's ρ = {rho:.2f}."
    ]
