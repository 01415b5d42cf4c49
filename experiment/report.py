"""The report of analysed runs: report.json, report.md and the PNG figures.

    report = write_report(analyses, settings, replay, out_dir, extra={"wall_time_s": 12.0})

Every MI in it is labelled with its estimator: `mi_bits` is the replays' (Ross's estimator on
motor symbols against sensor samples, `experiment.replay`), `in_situ_mi_bits` the in-run one
(the one pattern-row builder's, `analysis.summary`).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

from scipy.stats import combine_pvalues

from analysis.summary import IN_RUN_MI_ESTIMATOR
from analysis.travel import TRAVEL_THRESHOLD_M_PER_CYCLE
from experiment import figures
from experiment.claims import SIGNIFICANCE, claims
from experiment.explore import ExploreSettings
from experiment.replay import REPLAY_MI_ESTIMATOR, ReplaySettings
from experiment.run_analysis import RunAnalysis, information_vs_travel
from experiment.runs import RunRecord
from exploration.parameters import describe_start

REPORT_JSON = "report.json"
REPORT_MARKDOWN = "report.md"


def write_report(
    analyses: list[RunAnalysis],
    settings: ExploreSettings,
    replay: ReplaySettings,
    out_dir: Path,
    extra: dict[str, Any],
    controls: list[dict[str, Any]] | None = None,
    control_runs: list[RunRecord] | None = None,
) -> dict[str, Any]:
    """Write report.json, report.md and the PNG figures into `out_dir`; return the report.

    `controls` are the learning-off controls' summaries (`control_summary`), one per seed; each
    run's entry gets them as `control_*` keys (None without a control); `control_runs`, their
    records, add the TiPI figure of learning against control."""
    out_dir.mkdir(parents=True, exist_ok=True)
    all_patterns = [p for a in analyses for p in a.patterns]
    by_seed = {control["seed"]: control for control in controls or []}
    runs = [with_control(a.as_dict(), by_seed) for a in analyses]
    pooled = information_vs_travel(all_patterns)
    report = {
        "robot": settings.robot,
        "exploration": settings.as_dict() | {"seed": None},
        "replay": asdict(replay),
        "travel_threshold_mm_per_cycle": 1e3 * TRAVEL_THRESHOLD_M_PER_CYCLE,
        "runs": runs,
        "claims": claims(runs, pooled),
        "pooled_information_vs_travel": pooled,
        "markov_combined": markov_combined(runs),
        "figures": _figures(analyses, out_dir, control_runs),
    } | extra
    (out_dir / REPORT_JSON).write_text(json.dumps(_jsonable(report), indent=2) + "\n")
    (out_dir / REPORT_MARKDOWN).write_text(markdown_report(report))
    return report


CONTROL_KEYS = (
    "net_travel_mm",
    "path_mm",
    "patterns",
    "travelling_patterns",
    "markov_p",
    "tipi_first",
    "tipi_last",
    "fell_over_step",
)
"""What a run's entry states of its control, as `control_<key>`."""


def with_control(run: dict[str, Any], controls: dict[Any, dict[str, Any]]) -> dict[str, Any]:
    """A run's entry with its control's summary beside it (None where it has none)."""
    control = controls.get(run["seed"], {})
    return run | {f"control_{key}": control.get(key) for key in CONTROL_KEYS}


def markov_combined(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The seeds' Markov-surrogate p-values (learned, and controls') combined by Fisher's method:
    are there more patterns than a first-order Markov chain gives, over all seeds together?"""
    combined: dict[str, Any] = {"method": "fisher"}
    for prefix in ("", "control_"):
        values = [r[f"{prefix}markov_p"] for r in runs if _finite(r.get(f"{prefix}markov_p"))]
        p_value = float(combine_pvalues(values, method="fisher").pvalue) if values else None
        combined[f"{prefix}p_value"] = p_value
        combined[f"{prefix}seeds"] = len(values)
        combined[f"{prefix}seeds_below_0_05"] = sum(value < SIGNIFICANCE for value in values)
    return combined


def _figures(
    analyses: list[RunAnalysis], out_dir: Path, control_runs: list[RunRecord] | None = None
) -> list[str]:
    paths = [
        figures.plot_tipi(analyses, out_dir / "tipi.png"),
        *(
            [
                figures.plot_tipi_against_controls(
                    analyses, control_runs, out_dir / "tipi_controls.png"
                )
            ]
            if control_runs
            else []
        ),
        figures.plot_mi_vs_distance(analyses, out_dir / "mi_vs_distance.png"),
        figures.plot_pattern_counts(analyses, out_dir / "pattern_counts.png"),
    ]
    for analysis in analyses:
        name = f"patterns_seed{analysis.run.params.get('seed')}.png"
        paths.append(figures.plot_patterns(analysis, out_dir / name))
    return [path.name for path in paths]


def _jsonable(value: Any) -> Any:
    """NaN and infinities become None (JSON has neither)."""
    if isinstance(value, dict):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _number(value: Any, digits: int = 2) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}" if math.isfinite(value) else "–"
    return str(value)


def markdown_report(report: dict[str, Any]) -> str:
    """The report as Markdown: settings, per-seed summary, per-pattern table, claims."""
    runs = report["runs"]
    lines = [
        f"# TiPI exploration of the {report['robot']}: {len(runs)} run(s)",
        "",
        f"Wall time {_number(report.get('wall_time_s'), 0)} s with "
        f"{report.get('workers')} worker process(es).",
        "",
        f"Start: {describe_start(report['exploration'])}.",
        "",
        *_start_table(runs),
        "",
        "## Settings",
        "",
        "| exploration | value |",
        "| --- | --- |",
        *[f"| {k} | {v} |" for k, v in report["exploration"].items() if k != "seed"],
        "",
        "| replay | value |",
        "| --- | --- |",
        *[f"| {k} | {v} |" for k, v in report["replay"].items()],
        "",
        *_summary_table(runs),
        "",
        *_learning_minus_control(runs),
        "",
        *_pattern_table(runs),
        "",
        *_claims(report),
        "",
        "## Figures",
        "",
        *[f"![{name}]({name})" for name in report["figures"]],
        "",
    ]
    return "\n".join(lines)


def _start_table(runs: list[dict[str, Any]]) -> list[str]:
    rows = [
        "| seed | start | sensor scaling | sensor scale per channel (its units per controller "
        "unit) |",
        "| --- | --- | --- | --- |",
    ]
    for run in runs:
        scale = run.get("sensor_scale")
        shown = ", ".join(f"{value:.3g}" for value in scale) if scale else "–"
        rows.append(
            f"| {run['seed']} | {_number(run.get('start'))} | "
            f"{_number(run.get('sensor_scaling'))} | {shown} |"
        )
    return rows


def _summary_table(runs: list[dict[str, Any]]) -> list[str]:
    rows = [
        "## Per seed",
        "",
        "| seed | patterns (control) | shuffled (p) | Markov (p; control p) | cycle lengths | "
        "travelling | TiPI first → last 20 learning steps (nats; control) | net travel mm "
        "(control) | path mm | fell at step | Spearman MI vs distance |",
        "|" + " --- |" * 11,
    ]
    for run in runs:
        s, info = run["surrogates"], run["information_vs_travel"]
        rows.append(
            f"| {run['seed']} | {run['patterns']} ({_number(run['control_patterns'])}) | "
            f"{_number(s.get('shuffled_patterns_mean'))} ± {_number(s.get('shuffled_patterns_sd'))}"
            f" ({_number(s.get('shuffled_p_value'), 3)}) | "
            f"{_number(s.get('markov_patterns_mean'))} ± {_number(s.get('markov_patterns_sd'))}"
            f" ({_number(run['markov_p'], 3)}; {_number(run['control_markov_p'], 3)}) | "
            f"{', '.join(map(str, run['cycle_lengths'])) or '–'} | "
            f"{run['travelling_patterns']} of {run['patterns']} | "
            f"{_number(run['tipi_first'])} → {_number(run['tipi_last'])} "
            f"({_number(run['control_tipi_first'])} → {_number(run['control_tipi_last'])}) | "
            f"{_number(run['net_travel_mm'])} ({_number(run['control_net_travel_mm'])}) | "
            f"{_number(run['path_mm'])} | {_number(run['fell_over_step'])} | "
            f"{_number(info.get('spearman_rho'))} |"
        )
    return rows


def _difference(learned: Any, control: Any, digits: int = 2) -> str:
    if not (_finite(learned) and _finite(control)):
        return "–"
    return f"{learned - control:+.{digits}f}"


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _learning_minus_control(runs: list[dict[str, Any]]) -> list[str]:
    """What learning adds: each seed's learned value minus its learning-off control's."""
    keys = ("net_travel_mm", "path_mm", "patterns", "travelling_patterns", "markov_p")
    rows = [
        "## Learning minus its control (same seed, noise and start, eps_c = eps_a = 0)",
        "",
        "| seed | net travel mm | path mm | patterns | travelling patterns | Markov p |",
        "|" + " --- |" * 6,
    ]
    for run in runs:
        cells = [
            _difference(run.get(key), run.get(f"control_{key}"), 3 if key == "markov_p" else 2)
            for key in keys
        ]
        rows.append(f"| {run['seed']} | " + " | ".join(cells) + " |")
    return rows


def _pattern_table(runs: list[dict[str, Any]]) -> list[str]:
    rows = [
        "## Patterns (travel by open-loop replay, mean ± s.d. over replays)",
        "",
        "Distance = magnitude of the mean horizontal displacement per cycle (± s.d. of the "
        "replays' projections on its direction); heading = its angle from the body's built +x "
        "axis, counter-clockwise positive; along / lateral = its components along and across "
        "that axis.",
        "",
        "| seed | # | key | period | cycles in run | mm / cycle | heading ° | mm / s | "
        "along mm / cycle | lateral mm / cycle | travels | in situ mm / cycle | "
        f"in situ MI bits ({IN_RUN_MI_ESTIMATOR}) | "
        f"replay MI bits ({REPLAY_MI_ESTIMATOR}; null) | p | H(M) bits | MI / H |",
        "|" + " --- |" * 17,
    ]
    for run in runs:
        for index, p in enumerate(run["pattern_table"], start=1):
            rows.append(
                f"| {run['seed']} | {index} | {'-'.join(map(str, p['key']))} | "
                f"{p['period_steps']} | {p['total_cycles']} | "
                f"{_number(p['distance_per_cycle_mm'], 3)} ± "
                f"{_number(p['distance_per_cycle_sd_mm'], 3)} | "
                f"{_number(p['heading_deg'], 0)} | {_number(p['speed_mm_s'], 4)} | "
                f"{_number(p['along_axis_per_cycle_mm'], 3)} | "
                f"{_number(p['lateral_per_cycle_mm'], 3)} | {_number(p['travels'])} | "
                f"{_number(p['in_situ_distance_per_cycle_mm'], 3)} | "
                f"{_number(p['in_situ_mi_bits'])} | {_number(p['mi_bits'])} "
                f"({_number(p['mi_null_mean_bits'])}) | {_number(p['mi_p_value'], 3)} | "
                f"{_number(p['motor_entropy_bits'])} | {_number(p['mi_over_entropy'])} |"
            )
    return rows


def _claims(report: dict[str, Any]) -> list[str]:
    runs = report["runs"]
    found = sum(r["patterns"] for r in runs)
    travelling = sum(r["travelling_patterns"] for r in runs)
    above_chance = sum(1 for r in runs if (r["surrogates"].get("markov_p_value") or 1.0) < 0.05)
    combined = report.get("markov_combined", {})
    lengths = sorted({n for r in runs for n in r["cycle_lengths"]})
    pooled = report["pooled_information_vs_travel"]
    rows = [
        "## The paper's claims, checked",
        "",
        "| claim | holds | value |",
        "| --- | --- | --- |",
        *[
            f"| {c['statement']} (`{c['id']}`) | **{_number(c['holds'])}** | {c['value']} |"
            for c in report["claims"]
        ],
        "",
        f"* Paper: six periodic patterns in 200 steps. Here: {found} patterns in {len(runs)} "
        f"run(s) ({', '.join(str(r['patterns']) for r in runs)} per seed); more than the "
        f"Markov surrogates (p < 0.05) in {above_chance} of {len(runs)} run(s); "
        f"all seeds together (Fisher's method) p = {_number(combined.get('p_value'), 3)}, "
        f"their controls p = {_number(combined.get('control_p_value'), 3)} "
        f"({combined.get('control_seeds_below_0_05')} of {combined.get('control_seeds')} "
        "below 0.05).",
        f"* Paper: cycles of 3 to 11 steps. Here: cycle lengths {lengths or 'none'}.",
        f"* Paper: 4 of 6 patterns travel. Here: {travelling} of {found} travel (mean "
        f"displacement vector over the replays longer than "
        f"{report['travel_threshold_mm_per_cycle']} mm per cycle and than twice the replays' "
        "s.d. along it, every replay within 90° of its direction; any direction counts).",
    ]
    rho = pooled.get("spearman_rho")
    if rho is None:
        rows.append(
            f"* Paper: high-MI patterns travel further. Here: not testable "
            f"({pooled.get('n_patterns', 0)} pattern(s), or no spread in MI or distance)."
        )
    else:
        high = pooled.get("high_mi_mean_abs_distance_mm")
        low = pooled.get("low_mi_mean_abs_distance_mm")
        verdict = "yes" if rho > 0 and pooled["spearman_p_value"] < 0.05 else "not shown"
        rows.append(
            f"* Paper: high-MI patterns travel further. Here, pooled over seeds: Spearman ρ = "
            f"{rho:.2f} (p = {pooled['spearman_p_value']:.3f}, {pooled['n_patterns']} patterns); "
            f"mean distance {_number(high, 3)} mm/cycle above the median MI vs "
            f"{_number(low, 3)} at or below; travelling share "
            f"{_number(pooled.get('high_mi_travelling_share'))} vs "
            f"{_number(pooled.get('low_mi_travelling_share'))}: **{verdict}**. With the in-run MI "
            f"of the patterns' own occurrences ({IN_RUN_MI_ESTIMATOR}): Spearman ρ = "
            f"{_number(pooled.get('in_situ_spearman_rho'))} (p = "
            f"{_number(pooled.get('in_situ_spearman_p_value'), 3)})."
        )
    ratio = pooled.get("median_mi_over_entropy")
    if ratio is not None and ratio > 0.9:
        rows.append(
            f"* Caveat: the replays are deterministic, so the MI is almost all of H(M) (median "
            f"MI / H(M) = {ratio:.2f}): it measures how many distinct motor states a cycle has. "
            f"With MI / H(M) instead, Spearman ρ = "
            f"{_number(pooled.get('normalised_spearman_rho'))} (p = "
            f"{_number(pooled.get('normalised_spearman_p_value'), 3)})."
        )
    check = report.get("check")
    if check:
        rows.append(
            f"* Replays ran at {check['replay_interval_s']} s per step; the furthest pattern "
            f"({'-'.join(map(str, check['pattern_key']))}) gave "
            f"{check['distance_per_cycle_mm']:.3f} mm/cycle at "
            f"{_number(check.get('heading_deg'), 0)}° there and "
            f"{check['distance_per_cycle_at_exploration_interval_mm']:.3f} mm/cycle at "
            f"{_number(check.get('heading_at_exploration_interval_deg'), 0)}° at the "
            f"exploration's {check['exploration_interval_s']} s."
        )
    return rows
