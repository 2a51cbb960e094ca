"""``bench report``: ``report.md`` and a self-contained ``report.html`` for a suite's folder.

Everything here is read from the suite's results (``results.parquet``, the cells' run folders);
the findings are computed from those numbers, never written by hand. The thesis's own figures
(``thesis_reference``) are printed beside ours, labelled as the thesis's.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.harness import metrics, suite_files
from benchmarks.harness.suite_runner import RESULTS
from simulation.errors import ConfigError
from simulation.vocabulary import PROFILES, TARGETS

from . import figures, ranking
from .thesis_reference import MEAN_BASELINE_VAL_LOSS, THESIS

#: The first line of a quick-profile report: its numbers test the pipeline, they are not results.
QUICK_BANNER = (
    "quick profile: a smoke test of the pipeline, not a result; the thesis comparison is left out "
    "(run the suite on the paper profile for that)"
)


def _cell_documents(folder: Path, suite_doc: dict) -> dict:
    return {
        cell["name"]: suite_files.read_cell_run(folder, cell) for cell in suite_doc["cells"] if cell["status"] == "ok"
    }


def cell_rows(results: pd.DataFrame, suite_doc: dict) -> list[dict]:
    """One summary row per cell, from the long-form results."""
    rows = []
    for cell in suite_doc["cells"]:
        part = results[results["cell"] == cell["name"]]
        row = {"cell": cell["name"], "status": cell["status"], "note": cell.get("reason") or cell.get("error") or ""}
        if not part.empty:
            first = part.iloc[0]
            row.update({k: first[k] for k in ("estimator", "window", "width", "features", "targets")})
        if cell["status"] == "ok":
            val = part[part["metric"] == "best_val_loss"].sort_values("trial")["value"].to_numpy()
            row["val_trials"] = val.tolist()
            row["val_min"] = float(np.min(val))
            row["val_mean"] = float(np.mean(val))
            row["val_ci"] = metrics.bootstrap_ci(val)
            selected = part[part["selected"] == True]  # noqa: E712 - pandas boolean mask
            row["n_params"] = selected.loc[selected["metric"] == "n_params", "value"].iloc[0]
            row["train_seconds"] = float(part.loc[part["metric"] == "train_seconds", "value"].mean())
            for target in TARGETS:
                target_rows = selected[selected["target"] == target]
                if target_rows.empty:
                    continue
                values = dict(zip(target_rows["metric"], target_rows["value"]))
                trials = part[(part["target"] == target) & (part["metric"] == "std")]["value"].to_numpy()
                row[target] = {**values, "std_trials": trials.tolist(), "std_ci": metrics.bootstrap_ci(trials)}
        rows.append(row)
    return rows


BOUNDARY_EDGES = np.arange(-2.0, 2.0001, 0.25)


def boundary_series(rows: list[dict], docs: dict) -> dict:
    """target -> {label: (bin centres, error sigma)} over the hip-to-boundary distance. With estimators
    to rank, one line per estimator at the ranking window (24 lines would hide each other); otherwise
    one per cell."""
    table = ranking.comparable(rows)
    window = ranking.ranking_window(table)
    if window is not None:
        labelled = [(f"{r['estimator']} (window {window})", r) for r in ranking.ranked(table, window)]
    else:
        labelled = [(r["cell"], r) for r in rows if r["status"] == "ok"]
    centres = (BOUNDARY_EDGES[:-1] + BOUNDARY_EDGES[1:]) / 2
    out = {t: {} for t in TARGETS}
    for label, row in labelled:
        frame = docs[row["cell"]]["predictions"]
        for target in TARGETS:
            if f"{target}_pred" in frame:
                error = frame[f"{target}_pred"].to_numpy() - frame[f"{target}_true"].to_numpy()
                out[target][label] = (
                    centres,
                    metrics.binned_std(error, frame["boundary_dist"].to_numpy(), BOUNDARY_EDGES),
                )
    return out


def _fmt(value, digits=4):
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    if isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer() and abs(value) > 100):
        return f"{int(value):,}"
    return f"{value:.{digits}f}"


def _cells_table(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    header = [
        "cell",
        "estimator",
        "window",
        "width",
        "features",
        "targets",
        "val loss min",
        "val loss mean [95% CI]",
        "slope μ",
        "slope σ",
        "slope σ (deg)",
        "compliance μ",
        "compliance σ",
        "compliance σ (N/m)",
        "params",
        "train s/trial",
        "status",
    ]
    body = []
    for r in rows:
        if r["status"] != "ok":
            body.append(
                [
                    r["cell"],
                    str(r.get("estimator", "")),
                    str(r.get("window", "")),
                    str(r.get("width", "")),
                    str(r.get("features", "")),
                    str(r.get("targets", "")),
                    "–",
                    "–",
                    "–",
                    "–",
                    "–",
                    "–",
                    "–",
                    "–",
                    "–",
                    "–",
                    f"{r['status']}: {r['note']}",
                ]
            )
            continue
        lo, hi = r["val_ci"]
        cells = [
            r["cell"],
            r["estimator"],
            str(r["window"]),
            str(r["width"]),
            r["features"],
            r["targets"],
            _fmt(r["val_min"]),
            f"{_fmt(r['val_mean'])} [{_fmt(lo)}, {_fmt(hi)}]",
        ]
        for target in TARGETS:
            t = r.get(target)
            cells += (
                [_fmt(t["mean"]), _fmt(t["std"]), _fmt(t["std_phys"], 3 if target == "slope" else 1)]
                if t
                else ["–"] * 3
            )
        cells += [_fmt(r["n_params"]), _fmt(r["train_seconds"], 1), "ok"]
        body.append(cells)
    return header, body


def _thesis_table(rows: list[dict]) -> tuple[list[str], list[list[str]]] | None:
    by_name = {r["cell"]: r for r in rows if r["status"] == "ok"}
    present = [name for name in THESIS if name in by_name]
    if not present:
        return None
    header = [
        "cell (thesis figure)",
        "val loss ours",
        "thesis",
        "ratio",
        "slope σ ours",
        "thesis",
        "ratio",
        "compliance σ ours",
        "thesis",
        "ratio",
    ]
    body = []
    for name in present:
        ours, ref = by_name[name], THESIS[name]
        line = [
            f"{name} (Fig. {ref['figure']})",
            _fmt(ours["val_min"]),
            _fmt(ref["val_loss"]),
            _fmt(ours["val_min"] / ref["val_loss"], 2),
        ]
        for target in TARGETS:
            if target in ref and ours.get(target):
                line += [
                    _fmt(ours[target]["std"]),
                    _fmt(ref[target]["sigma"]),
                    _fmt(ours[target]["std"] / ref[target]["sigma"], 2),
                ]
            else:
                line += ["–", "–", "–"]
        body.append(line)
    return header, body


def _table_5_1(rows: list[dict], with_thesis: bool = True) -> tuple[list[str], list[list[str]]] | None:
    by_name = {r["cell"]: r for r in rows if r["status"] == "ok"}
    names = {"Slope": "separate_slope", "Compliance": "separate_compliance", "Shared": "shared"}
    if not all(n in by_name for n in names.values()):
        return None
    trials = max(len(by_name[n]["val_trials"]) for n in names.values())
    header = ["test"] + [f"trial {k + 1}" for k in range(trials)] + ["thesis trials"]
    body = []
    for label, name in names.items():
        values = by_name[name]["val_trials"]
        body.append(
            [label]
            + [_fmt(v) for v in values]
            + ["–"] * (trials - len(values))
            + [", ".join(_fmt(v) for v in THESIS[name]["val_trials"])]
        )
    summed = [
        a + b for a, b in zip(by_name["separate_slope"]["val_trials"], by_name["separate_compliance"]["val_trials"])
    ]
    body.append(
        ["Slope + Compliance"]
        + [_fmt(v) for v in summed]
        + ["–"] * (trials - len(summed))
        + [
            ", ".join(
                _fmt(a + b)
                for a, b in zip(THESIS["separate_slope"]["val_trials"], THESIS["separate_compliance"]["val_trials"])
            )
        ]
    )
    if not with_thesis:
        return header[:-1], [line[:-1] for line in body]
    return header, body


def _ranking_table(rows: list[dict], docs: dict) -> tuple[str, tuple[list[str], list[list[str]]]] | None:
    table = ranking.comparable(rows)
    window = ranking.ranking_window(table)
    if window is None:
        return None
    header = [
        "rank",
        "estimator",
        "mean σ",
        "slope σ",
        "slope σ (deg)",
        "slope σ, trials' mean [95% CI]",
        "compliance σ",
        "compliance σ (N/m)",
        "compliance σ, trials' mean [95% CI]",
        "σ far / near slope",
        "σ far / near compliance",
        "val loss min",
        "trials",
        "params",
        "train s/trial",
        "predict µs/window",
    ]
    body = []
    for k, r in enumerate(ranking.ranked(table, window), start=1):
        line = [str(k), r["estimator"], _fmt(ranking.score(r))]
        for target in TARGETS:
            t = r[target]
            lo, hi = t["std_ci"]
            trials = float(np.mean(t["std_trials"])) if t.get("std_trials") else float("nan")
            line += [
                _fmt(t["std"]),
                _fmt(t["std_phys"], 3 if target == "slope" else 1),
                f"{_fmt(trials)} [{_fmt(lo)}, {_fmt(hi)}]",
            ]
        line += [f"{_fmt(r[t]['std_far'], 3)} / {_fmt(r[t]['std_near'], 3)}" for t in TARGETS]
        predict = docs[r["cell"]]["metrics"].get("predict_us_per_window")
        line += [
            _fmt(r["val_min"]),
            str(len(r["val_trials"])),
            _fmt(r["n_params"]) if r["n_params"] else "–",
            _fmt(r["train_seconds"], 1),
            f"{predict:,.0f}" if predict is not None else "–",
        ]
        body.append(line)
    return f"Estimators ranked at window {window}", (header, body)


def _window_table(rows: list[dict]) -> tuple[list[str], list[list[str]]] | None:
    windows, multi = ranking.window_table(ranking.comparable(rows))
    if not multi:
        return None
    header = ["estimator"] + [f"{t} σ @ {w}" for t in TARGETS for w in windows]
    body = [
        [name] + [_fmt(cells[w][t]["std"], 3) if w in cells else "–" for t in TARGETS for w in windows]
        for name, cells in sorted(multi.items(), key=lambda kv: ranking.score(kv[1][max(kv[1])]))
    ]
    return header, body


def findings(rows: list[dict]) -> list[str]:
    """The thesis's conclusions, each checked against our numbers (section 5.7)."""
    ok = {r["cell"]: r for r in rows if r["status"] == "ok"}
    out = []

    def sigma(name, target):
        return ok[name][target]["std"] if name in ok and ok[name].get(target) else None

    def verdict(holds):
        return "holds" if holds else "does not hold"

    windows = sorted(
        (r["window"], r)
        for r in ok.values()
        if r["estimator"] == "lstm" and r["features"] == "all" and r["targets"] == "both" and r["width"] == 128
    )
    if len({w for w, _ in windows}) >= 2:
        for target in TARGETS:
            series = [(w, r[target]["std"]) for w, r in windows if r.get(target)]
            monotone = all(b[1] <= a[1] for a, b in zip(series, series[1:]))
            out.append(
                f"Longer windows estimate {target} better: {verdict(monotone)} "
                f"(σ by window: {', '.join(f'{w}: {s:.3f}' for w, s in series)})."
            )
    if "shared" in ok and "half_width" in ok:
        worse = all((sigma("half_width", t) or 0) >= (sigma("shared", t) or 0) for t in TARGETS)
        out.append(
            f"Half width is worse: {verdict(worse)} (σ slope {sigma('half_width', 'slope'):.3f} vs "
            f"{sigma('shared', 'slope'):.3f}, compliance {sigma('half_width', 'compliance'):.3f} vs "
            f"{sigma('shared', 'compliance'):.3f}; val loss {ok['half_width']['val_min']:.4f} vs "
            f"{ok['shared']['val_min']:.4f})."
        )
    if "state_only" in ok and "forces_only" in ok:
        s_state, s_forces = sigma("state_only", "slope"), sigma("forces_only", "slope")
        c_state, c_forces = sigma("state_only", "compliance"), sigma("forces_only", "compliance")
        out.append(
            f"State features carry slope better than foot forces: {verdict(s_state < s_forces)} "
            f"(slope σ {s_state:.3f} from state vs {s_forces:.3f} from forces)."
        )
        out.append(
            f"Foot forces carry compliance better than state: {verdict(c_forces < c_state)} "
            f"(compliance σ {c_forces:.3f} from forces vs {c_state:.3f} from state)."
        )
        if "shared" in ok:
            better = all(sigma("shared", t) < min(sigma("state_only", t), sigma("forces_only", t)) for t in TARGETS)
            out.append(
                f"All features beat either group alone: {verdict(better)} (slope σ {sigma('shared', 'slope'):.3f}, "
                f"compliance σ {sigma('shared', 'compliance'):.3f} with all features)."
            )
    if all(n in ok for n in ("shared", "separate_slope", "separate_compliance")):
        ratios = [sigma("shared", t) / sigma(f"separate_{t}", t) for t in TARGETS]
        about = all(r <= 1.15 for r in ratios)
        out.append(
            f"A shared network does about as well as separate ones (within 15 %): {verdict(about)} "
            f"(σ shared / separate: slope {ratios[0]:.2f}, compliance {ratios[1]:.2f})."
        )
    return out


def _markdown_table(header, body) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def _html_table(header, body) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"


def find_suite_folder(suite: str, profile: str | None = None) -> Path:
    """The folder ``bench report SUITE`` reads: ``suite`` itself when it is a folder, else the suite's
    folder in the cache for ``profile``, or for the one profile it has been run on when none is given."""
    from benchmarks.harness.suite import load
    from simulation import cache

    if Path(suite).is_dir():
        return Path(suite)
    if profile is not None and profile not in PROFILES:
        raise ConfigError(f"unknown profile {profile!r}; known: {', '.join(PROFILES)}")
    name = load(suite).name
    root = cache.cache_root() / "suites"
    found = [p for p in PROFILES if (root / f"{name}-{p}").is_dir()]
    run_it = f"run `bench suite {suite}{f' --profile {profile}' if profile else ''}` first"
    if profile is not None:
        if profile not in found:
            have = f"; it has been run on: {', '.join(found)}" if found else ""
            raise ConfigError(f"suite {name} has no {profile} results in {root}{have}; {run_it}")
        return root / f"{name}-{profile}"
    if not found:
        raise ConfigError(f"suite {name} has no results in {root}; {run_it}")
    if len(found) > 1:
        raise ConfigError(f"suite {name} has results for the profiles {', '.join(found)}; choose one with --profile")
    return root / f"{name}-{found[0]}"


def write_report(folder) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html`` and ``figures/`` into a suite folder."""
    folder = Path(folder)
    suite_path = folder / "suite.json"
    if not suite_path.is_file() or not (folder / RESULTS).is_file():
        raise ConfigError(f"{folder} is not a finished suite folder (no suite.json / {RESULTS})")
    suite_doc = suite_files.read_suite_doc(folder)
    md_path, html_path = folder / "report.md", folder / "report.html"
    stamp_path = folder / ".report-inputs"
    inputs = _inputs_digest(folder, suite_doc)
    if md_path.is_file() and html_path.is_file() and stamp_path.is_file() and stamp_path.read_text() == inputs:
        return md_path, html_path  # nothing changed since the report was written
    results = suite_files.read_results(folder, RESULTS)
    rows = cell_rows(results, suite_doc)
    docs = _cell_documents(folder, suite_doc)
    drawn = figures.suite_figures(folder / "figures", rows, docs, boundary_series(rows, docs))
    sections = [
        (
            "Cells",
            _cells_table(rows),
            "Validation loss: lowest over trials, and the mean over trials with a "
            "95 % bootstrap interval. Test errors (μ, σ) are the selected trial's (lowest validation loss) on "
            f"{next(iter(docs.values()))['metrics']['n_test'] if docs else 0} test windows, normalised by the "
            "training labels' σ, and σ in physical units.",
        )
    ]
    # A quick profile is a smoke test of the pipeline: its numbers mean nothing beside the thesis's.
    smoke_test = suite_doc.get("profile") == "quick"
    table_5_1 = _table_5_1(rows, with_thesis=not smoke_test)
    if table_5_1:
        sections.append(
            (
                "Table 5.1 on our data: validation losses per trial, shared against separate",
                table_5_1,
                "" if smoke_test else "The last column is the thesis's own Table 5.1.",
            )
        )
    thesis = None if smoke_test else _thesis_table(rows)
    if thesis:
        sections.append(
            (
                "Beside the thesis's published figures",
                thesis,
                "Thesis columns: the lowest validation loss and the test σ from the captions of Figs. 5.3–5.11 "
                f"(normalised units). The thesis's mean-label validation loss was {MEAN_BASELINE_VAL_LOSS}.",
            )
        )
    ranked = _ranking_table(rows, docs)
    if ranked:
        sections.insert(
            0,
            (
                ranked[0],
                ranked[1],
                "Sorted by the mean over targets of the selected trial's test σ "
                "(normalised; the selected trial has the lowest validation loss). Beside it, the mean of "
                "the trials' σ with a 95 % bootstrap interval (a single trial has none). σ far / "
                f"near: more / less than {metrics.NEAR_BOUNDARY_M} m from a segment boundary. Predict: "
                "median time to estimate one window at a time, as a walking agent would.",
            ),
        )
    by_window = _window_table(rows)
    if by_window:
        sections.insert(
            1 if ranked else 0,
            (
                "σ against window, per estimator",
                by_window,
                "The selected trial's test σ (normalised) at each window it was run at.",
            ),
        )
    found = [] if smoke_test else findings(rows)
    compared = ranking.findings(ranking.comparable(rows), {n: d["predictions"] for n, d in docs.items()})
    train_total = float(results.loc[results["metric"] == "train_seconds", "value"].sum())
    cell_total = float(sum(c.get("seconds") or 0 for c in suite_doc["cells"]))
    cost = (
        f"Time in cells: {cell_total:.0f} s, of which {train_total:.0f} s ({train_total / cell_total:.0%}) in the "
        f"estimators' fit(); the rest is the harness (data loading, testing, writing)."
        if cell_total
        else ""
    )
    from benchmarks.harness.versions import code_version

    current = code_version()
    version_note = (
        ""
        if current == suite_doc["code_version"]
        else f"These results were made by code version {suite_doc['code_version']}; the code reading them "
        f"now is {current}. A rerun of the suite would run its cells again."
    )
    commit = suite_doc.get("commit") or "not recorded"
    stamp = (
        f"Suite `{suite_doc['suite']}` on the `{suite_doc['profile']}` profile, "
        f"dataset {suite_doc['dataset_hash'][:16]}, "
        f"code {suite_doc['code_version']}, commit {commit}; produced by `bench suite {suite_doc['suite']} --profile "
        f"{suite_doc['profile']} --jobs {suite_doc['jobs']}` ({suite_doc['wall_seconds']:.0f} s wall for the "
        f"{suite_doc['cells_run']} cells it ran; {suite_doc['cell_seconds']:.0f} s in cells in all)."
    )
    banner = QUICK_BANNER if smoke_test else ""
    md = (
        [f"# Report: {suite_doc['suite']}", ""]
        + ([f"> **{banner}**", ""] if banner else [])
        + [stamp, ""]
        + [line for note in (cost, version_note) if note for line in (note, "")]
    )
    html_parts = [f"<h1>Report: {html.escape(suite_doc['suite'])}</h1>"]
    if banner:
        html_parts.append(f"<p><strong>{html.escape(banner)}</strong></p>")
    html_parts += [f"<p>{html.escape(note)}</p>" for note in (stamp, cost, version_note) if note]
    for title, (header, body), note in sections:
        md += [f"## {title}", "", note, "", _markdown_table(header, body), ""]
        html_parts += [f"<h2>{html.escape(title)}</h2>", f"<p>{html.escape(note)}</p>", _html_table(header, body)]
    for title, items in (
        ("Estimators compared (computed from the numbers above)", compared),
        ("The thesis's conclusions on our data (computed from the numbers above)", found),
    ):
        if items:
            md += [f"## {title}", ""] + [f"- {f}" for f in items] + [""]
            html_parts += [
                f"<h2>{html.escape(title)}</h2>",
                "<ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in items) + "</ul>",
            ]
    if suite_doc.get("stale_cells"):
        note = f"{len(suite_doc['stale_cells'])} cell folder(s) from another code version or spec are not included."
        md += [note, ""]
        html_parts.append(f"<p>{html.escape(note)}</p>")
    md += ["## Figures", ""]
    html_parts.append("<h2>Figures</h2>")
    for path, caption in drawn:
        md += [f"![{caption}](figures/{path.name})", "", f"*{caption}*", ""]
        data = base64.b64encode(path.read_bytes()).decode()
        html_parts.append(
            f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(caption)}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    md_path.write_text("\n".join(md))
    style = (
        "body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse;font-size:12px}"
        "td,th{border:1px solid #ccc;padding:3px 6px}img{max-width:100%}"
    )
    html_path.write_text(
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(suite_doc['suite'])}"
        f"</title><style>{style}</style></head><body>{''.join(html_parts)}</body></html>"
    )
    stamp_path.write_text(inputs)
    return md_path, html_path


def _inputs_digest(folder: Path, suite_doc: dict) -> str:
    """What a report is made from: the results table, the suite document and this module's code."""
    import hashlib

    digest = hashlib.sha256((folder / RESULTS).read_bytes())
    cells = [{k: c.get(k) for k in ("name", "key", "status", "reason", "error")} for c in suite_doc["cells"]]
    digest.update(
        json.dumps(
            [cells, suite_doc["code_version"], suite_doc["dataset_hash"], suite_doc.get("profile")], sort_keys=True
        ).encode()
    )
    digest.update(_CODE_DIGEST.encode())
    return digest.hexdigest()


def _code_digest() -> str:
    """This module's, plots' and ranking's source as loaded (read at import, not when a report is written)."""
    import hashlib

    return hashlib.sha256(
        b"".join(Path(f).read_bytes() for f in (__file__, figures.__file__, ranking.__file__))
    ).hexdigest()


_CODE_DIGEST = _code_digest()
