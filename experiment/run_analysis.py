"""The paper's analysis of recorded explorations: patterns, chance level, travel, information.

For each run (`specs/analysis.md` §C): the periodic motor patterns (`analysis.patterns`),
their count against shuffled and Markov surrogates, each pattern's travel distance by open-loop
replay (`experiment.replay`) and the sensor-motor MI of those replays at equal step counts. Replays
are independent jobs; pass `mapper` (e.g. a process pool's `map`) to spread them over cores.

    analyses = analyse_runs([record], ReplaySettings(), mapper=pool.map)
    analyses[0].as_dict()
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from analysis.gaits import gait_kind
from analysis.patterns import Pattern, find_patterns, pattern_surrogates
from analysis.posture import fell_over_step
from analysis.summary import IN_RUN_MI_ESTIMATOR, PatternSummary, summarise
from analysis.travel import PlanarTravel, net_travel_m, path_length_m, planar_travel
from experiment.progress import Progress, no_progress
from experiment.replay import (
    REPLAY_MI_ESTIMATOR,
    Replay,
    ReplayInformation,
    ReplaySettings,
    replay_information,
    replay_pattern,
)
from experiment.runs import RunRecord
from exploration.parameters import as_recorded

PATTERN_SURROGATES = 200
"""Surrogate symbol sequences of each kind (shuffled, Markov) per run."""

Mapper = Callable[[Callable[..., Any], Iterable[Any]], Iterator[Any]]
"""``map``-like: apply a function to each item (builtin `map`, `Executor.map`)."""

ReplayJob = tuple[str, np.ndarray, ReplaySettings, int]


@dataclass(frozen=True, eq=False)
class PatternResult:
    """One pattern of a run with its replays and information.

    Attributes:
        pattern: the pattern as found (key, period, occurrences, motor prototype).
        replays: the open-loop replays of its prototype.
        information: MI of those replays.
        in_run: the pattern's row as every report shows it (`analysis.summary`): travel per
            cycle during the run's own occurrences (secondary: mixes transitions and learning)
            and the in-run sensor-motor MI.
    """

    pattern: Pattern
    replays: tuple[Replay, ...]
    information: ReplayInformation
    in_run: PatternSummary

    @property
    def displacements_per_cycle_m(self) -> np.ndarray:
        """(replays, 2) each replay's horizontal displacement per cycle in the body's frame
        (along the body axis, across it to the left), m."""
        return np.array([r.displacement_per_cycle_m for r in self.replays]).reshape(-1, 2)

    @property
    def travel(self) -> PlanarTravel:
        """The replays' mean displacement vector, its magnitude, heading and spread, and whether
        the pattern travels (`analysis.travel.planar_travel`)."""
        return planar_travel(self.displacements_per_cycle_m)

    @property
    def distance_per_cycle_m(self) -> float:
        """Magnitude of the mean displacement per cycle over the replays (m)."""
        return self.travel.distance_m

    @property
    def heading_deg(self) -> float:
        """Heading of the mean displacement from the body's built +x axis (degrees, counter-
        clockwise positive, in (−180, 180]; NaN for none)."""
        return self.travel.heading_deg

    @property
    def distance_sd_m(self) -> float:
        """s.d. over replays of their displacements' projections on the mean direction (m)."""
        return self.travel.spread_m

    @property
    def direction_consistent(self) -> bool:
        """Every replay moved within 90° of the mean direction."""
        return self.travel.direction_consistent

    @property
    def travels(self) -> bool:
        """The travel rule of `analysis.travel.planar_travel`: the mean displacement vector's
        magnitude is > 0.1 mm per cycle and > 2 s.d. (of the replays' projections on its
        direction), and every replay moved within 90° of it."""
        return self.travel.travels

    def as_dict(self) -> dict[str, Any]:
        """Plain values for the JSON report (distances in mm)."""
        speeds = np.array([r.distance_per_second_m_s for r in self.replays])
        along, lateral = self.displacements_per_cycle_m.T
        travel = self.travel
        info = self.information
        return {
            "key": list(self.pattern.key),
            "period_steps": self.pattern.period,
            "occurrences": [
                {"start_step": o.start_step, "end_step": o.end_step, "cycles": o.cycles}
                for o in self.pattern.occurrences
            ],
            "total_cycles": self.pattern.total_cycles,
            "motor_prototype": np.round(self.pattern.motor_prototype, 4).tolist(),
            "distance_per_cycle_mm": 1e3 * travel.distance_m,
            "distance_per_cycle_sd_mm": 1e3 * travel.spread_m,
            "heading_deg": travel.heading_deg,
            "distance_per_cycle_replays_mm": [1e3 * r.distance_per_cycle_m for r in self.replays],
            "heading_replays_deg": [r.heading_deg for r in self.replays],
            "along_axis_per_cycle_mm": 1e3 * float(travel.mean_m[0]),
            "along_axis_per_cycle_sd_mm": 1e3 * _sd(along),
            "lateral_per_cycle_mm": 1e3 * float(travel.mean_m[1]),
            "lateral_per_cycle_sd_mm": 1e3 * _sd(lateral),
            "speed_mm_s": 1e3 * float(np.mean(speeds)),
            "speed_sd_mm_s": 1e3 * _sd(speeds),
            "direction_consistent": travel.direction_consistent,
            "travels": travel.travels,
            "in_situ_distance_per_cycle_mm": _mm(self.in_run.travel_per_cycle_m),
            "in_situ_displacement_per_cycle_mm": (
                1e3 * self.in_run.displacement_per_cycle_m
            ).tolist(),
            "in_situ_mi_bits": self.in_run.mi_bits,
            "in_situ_mi_estimator": IN_RUN_MI_ESTIMATOR,
            "mi_bits": info.mi_bits,
            "mi_estimator": REPLAY_MI_ESTIMATOR,
            "mi_null_mean_bits": info.null_mean_bits,
            "mi_null_sd_bits": info.null_sd_bits,
            "mi_excess_bits": info.excess_bits,
            "mi_p_value": info.p_value,
            "motor_entropy_bits": info.motor_entropy_bits,
            "mi_over_entropy": info.normalised,
            "mi_steps": info.n_steps,
        }


@dataclass(frozen=True, eq=False)
class RunAnalysis:
    """The analysis of one run.

    Attributes:
        run: the recorded exploration.
        patterns: its patterns in order of first occurrence, with replays and MI.
        surrogate_patterns: observed, shuffled and Markov pattern counts.
    """

    run: RunRecord
    patterns: tuple[PatternResult, ...]
    surrogate_patterns: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        """Plain values for the JSON report."""
        run = self.run
        displacement = run.displacement_m()[-1] if run.n_steps else np.zeros(3)
        return {
            "seed": run.params.get("seed"),
            "robot": run.params.get("robot"),
            **start_of(run),
            "steps": run.n_steps,
            "exploration_wall_time_s": run.params.get("wall_time_s"),
            "net_travel_mm": 1e3 * net_travel_m(run.com_position_m, run.start_com_position_m),
            "path_mm": 1e3 * path_length_m(run.com_position_m, run.start_com_position_m),
            "displacement_mm": (1e3 * displacement).tolist(),
            "patterns": len(self.patterns),
            "travelling_patterns": sum(p.travels for p in self.patterns),
            "markov_p": self.surrogate_patterns.get("markov_p_value"),
            "tipi_first": learning_tipi(run.tipi)[0],
            "tipi_last": learning_tipi(run.tipi)[1],
            "fell_over_step": fell_over_step(acceleration_g(run), first_step=1),
            "motor_sign_changes": int(np.sum(np.diff(run.motors > 0, axis=0))),
            "surrogates": self.surrogate_patterns,
            "cycle_lengths": [p.pattern.period for p in self.patterns],
            "gaits": [gait_kind(p.pattern.motor_prototype) for p in self.patterns],
            "period_two_patterns": period_two_rows(run),
            "information_vs_travel": information_vs_travel(self.patterns),
            "pattern_table": [p.as_dict() for p in self.patterns],
        }


def start_of(run: RunRecord) -> dict[str, Any]:
    """Which start a run used: `start` (the initial C: "neutral" or the "seeded_wave" control),
    `sensor_scaling` ("calibrated" or "fixed") and `sensor_scale`, the scale of each sensor
    channel that its controller saw as 1 (the calibrated ones, in the channels' units); None
    where the run's record does not say. A TiPI run recorded before the neutral default has no
    `start` and ran the seeded wave with fixed scales (`as_recorded`)."""
    params = as_recorded(run.params) if "eps_c" in run.params else run.params
    return {key: params.get(key) for key in ("start", "sensor_scaling", "sensor_scale")}


def period_two_rows(run: RunRecord) -> list[dict[str, Any]]:
    """Alternations of two motor states (period 2): reported in their own rows, since the
    paper's patterns are cycles of 3 or more steps (`analysis.patterns.MIN_PERIOD`)."""
    if run.n_steps < 4:
        return []
    rows = []
    for pattern in find_patterns(run.motors, min_period=2, max_period=2):
        summary = summarise(
            pattern, run.motors, run.sensors, run.com_position_m, run.start_com_position_m
        )
        rows.append(
            {
                "key": list(pattern.key),
                "total_cycles": pattern.total_cycles,
                "occurrences": len(pattern.occurrences),
                "in_situ_distance_per_cycle_mm": _mm(summary.travel_per_cycle_m),
                "gait": gait_kind(pattern.motor_prototype),
            }
        )
    return rows


TIPI_WARMUP_STEPS = 20
"""TiPI learns from its 21st step on (tipi.md §3: calls 0–19 are the warm-up)."""

TIPI_SUMMARY_STEPS = 20
"""Steps averaged for the TiPI at the start and at the end of learning."""


def learning_tipi(tipi: np.ndarray) -> tuple[float | None, float | None]:
    """Mean online TiPI (nats) over the first and over the last `TIPI_SUMMARY_STEPS` learning
    steps that have an estimate (the controller reports none, NaN, until its window has enough
    samples); None where the run has none."""
    learning = np.asarray(tipi[TIPI_WARMUP_STEPS:], dtype=np.float64)
    estimated = learning[np.isfinite(learning)]
    return _mean(estimated[:TIPI_SUMMARY_STEPS]), _mean(estimated[-TIPI_SUMMARY_STEPS:])


def acceleration_g(run: RunRecord) -> np.ndarray:
    """(n_steps, 3) the accelerometer channels (unit g) of a run, NaN if it has none."""
    columns = [i for i, (_, unit, _, _) in enumerate(run.sensor_channels) if unit == "g"]
    if len(columns) != 3:
        return np.full((run.n_steps, 3), np.nan)
    return run.sensors[:, columns]


def analyse_runs(
    runs: list[RunRecord],
    settings: ReplaySettings,
    mapper: Mapper = map,
    seed: int = 0,
    progress: Progress = no_progress,
) -> list[RunAnalysis]:
    """Analyse several runs; all their replays go through one `mapper` call (shown by
    `progress` as they come back)."""
    found = [find_patterns(run.motors) if run.n_steps else [] for run in runs]
    jobs = [
        job
        for run, patterns in zip(runs, found, strict=True)
        for pattern in patterns
        for job in _replay_jobs(run, pattern, settings)
    ]
    replays = iter(list(progress(mapper(_replay_job, jobs), len(jobs), "replays")))
    rng = np.random.default_rng(seed)
    analyses = []
    for run, patterns in zip(runs, found, strict=True):
        results = []
        for pattern in patterns:
            own = tuple(next(replays) for _ in range(settings.replays))
            results.append(
                PatternResult(
                    pattern=pattern,
                    replays=own,
                    information=replay_information(list(own), settings, rng),
                    in_run=summarise(
                        pattern,
                        run.motors,
                        run.sensors,
                        run.com_position_m,
                        run.start_com_position_m,
                    ),
                )
            )
        analyses.append(RunAnalysis(run, tuple(results), _surrogate_counts(run, rng)))
    return analyses


def _replay_jobs(run: RunRecord, pattern: Pattern, settings: ReplaySettings) -> list[ReplayJob]:
    robot = str(run.params.get("robot", "inchworm"))
    cycle = np.array(pattern.motor_prototype)
    return [(robot, cycle, settings, index) for index in range(settings.replays)]


def _replay_job(job: ReplayJob) -> Replay:
    robot, cycle, settings, seed = job
    return replay_pattern(robot, cycle, settings, seed=seed)


def control_summary(run: RunRecord, seed: int = 1) -> dict[str, Any]:
    """What the report states of a learning-off control run: its net travel and path, its
    patterns against the Markov chance level, its TiPI, whether it fell (no replays: a control's
    patterns are counted, not measured)."""
    found = find_patterns(run.motors) if run.n_steps else []
    surrogates = _surrogate_counts(run, np.random.default_rng(seed))
    tipi_first, tipi_last = learning_tipi(run.tipi)
    return {
        "seed": run.params.get("seed"),
        "net_travel_mm": 1e3 * net_travel_m(run.com_position_m, run.start_com_position_m),
        "path_mm": 1e3 * path_length_m(run.com_position_m, run.start_com_position_m),
        "patterns": len(found),
        "cycle_lengths": [pattern.period for pattern in found],
        "markov_p": surrogates.get("markov_p_value"),
        "tipi_first": tipi_first,
        "tipi_last": tipi_last,
        "fell_over_step": fell_over_step(acceleration_g(run), first_step=1),
    }


def _surrogate_counts(run: RunRecord, rng: np.random.Generator) -> dict[str, Any]:
    if run.n_steps < 2:
        return {"observed_patterns": 0}
    counts = pattern_surrogates(run.motors, rng=rng, n_surrogates=PATTERN_SURROGATES)
    summary: dict[str, Any] = {
        "observed_patterns": counts.observed_patterns,
        "observed_runs": counts.observed_runs,
        "n_surrogates": PATTERN_SURROGATES,
    }
    for kind in ("shuffled", "markov"):
        values = getattr(counts, f"{kind}_patterns")
        summary[f"{kind}_patterns_mean"] = float(np.mean(values))
        summary[f"{kind}_patterns_sd"] = _sd(values)
        # One-sided: how often chance finds at least as many patterns as the run.
        summary[f"{kind}_p_value"] = float(
            (1 + np.count_nonzero(values >= counts.observed_patterns)) / (1 + len(values))
        )
    return summary


def information_vs_travel(patterns: Iterable[PatternResult]) -> dict[str, Any]:
    """Do high-MI patterns travel further? Rank correlation and a median split.

    `spearman_rho` between MI (bits) and the distance per cycle, the magnitude of the mean
    horizontal displacement (`normalised_spearman_rho`: the same with MI / H(M);
    `in_situ_spearman_rho`: with the in-run MI of the pattern's own noisy occurrences, which can
    differ from H(M)); `high_mi_*` and `low_mi_*` are the mean distance (mm per cycle) and the
    share of travelling patterns above and at or below the median MI. Fewer than 3 patterns, or
    no spread, give no correlation (None).
    """
    results = list(patterns)
    if not results:
        return {"n_patterns": 0}
    mi = np.array([p.information.mi_bits for p in results])
    distance = np.abs([p.distance_per_cycle_m for p in results]) * 1e3
    travels = np.array([p.travels for p in results])
    summary: dict[str, Any] = {"n_patterns": len(results)}
    normalised = np.array([p.information.normalised for p in results])
    summary |= _rank_correlation("", mi, distance)
    # The same question on the noisy closed-loop occurrences, where MI can differ from H(M).
    in_situ = np.array([np.nan if p.in_run.mi_bits is None else p.in_run.mi_bits for p in results])
    summary |= _rank_correlation("in_situ_", in_situ, distance)
    # MI is capped by H(M); MI / H(M) tells whether the sensors say more than the cycle length.
    summary |= _rank_correlation("normalised_", normalised, distance)
    summary["median_mi_over_entropy"] = _median(normalised)
    high = mi > np.median(mi)
    for name, members in (("high_mi", high), ("low_mi", ~high)):
        summary[f"{name}_patterns"] = int(np.count_nonzero(members))
        summary[f"{name}_mean_abs_distance_mm"] = _mean(distance[members])
        summary[f"{name}_travelling_share"] = _mean(travels[members].astype(float))
    return summary


def _rank_correlation(prefix: str, x: np.ndarray, y: np.ndarray) -> dict[str, float | None]:
    finite = np.isfinite(x) & np.isfinite(y)
    x, y = x[finite], y[finite]
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return {f"{prefix}spearman_rho": None, f"{prefix}spearman_p_value": None}
    rho, p_value = spearmanr(x, y)
    return {f"{prefix}spearman_rho": float(rho), f"{prefix}spearman_p_value": float(p_value)}


def _mm(value_m: float | None) -> float | None:
    return None if value_m is None else 1e3 * value_m


def _median(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else None


def _sd(values: np.ndarray) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def _mean(values: np.ndarray) -> float | None:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    return float(np.mean(values)) if values.size else None
