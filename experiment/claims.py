"""The paper's claims, checked on a report's runs: each a `{"id", "statement", "holds", "value"}`.

What TiPI *discovers* is what it adds over its learning-off control on the same seed, so the
claims that compare (`learning_beats_control`, `tipi_rises`) need the controls; without them they
do not hold (value None). A claim is stated over every run of the report: "in every seed" means
every seed reported, "in ≥ 8 of 10" means in at least `MOST_SHARE` of them.
"""

from __future__ import annotations

import math
from typing import Any

MIN_CYCLE, MAX_CYCLE = 3, 11
"""The paper's cycle lengths (steps)."""

TRAVELLING_SHARE = 4 / 6
"""The paper: 4 of 6 patterns travel."""

MOST_SHARE = 0.8
"""'In most seeds' (≥ 8 of 10)."""

FLAT_TIPI_NATS = 0.1
"""A control's TiPI is flat when its last and first learning-step means differ by less."""

SIGNIFICANCE = 0.05

CLAIM_IDS = (
    "patterns_cycles_3_11",
    "most_patterns_travel",
    "high_mi_travels_further",
    "synchronous_and_wave",
    "learning_beats_control",
    "tipi_rises",
)


def claims(runs: list[dict[str, Any]], pooled: dict[str, Any]) -> list[dict[str, Any]]:
    """The claims of `CLAIM_IDS`, checked on per-seed run summaries (`RunAnalysis.as_dict` with
    the `control_*` keys) and the pooled MI–travel correlation."""
    return [
        _cycles(runs),
        _travelling(runs),
        _information(pooled),
        _gaits(runs),
        _learning_beats_control(runs),
        _tipi_rises(runs),
    ]


def _claim(claim_id: str, statement: str, holds: bool, value: Any) -> dict[str, Any]:
    return {"id": claim_id, "statement": statement, "holds": bool(holds), "value": value}


def _cycles(runs: list[dict[str, Any]]) -> dict[str, Any]:
    within = [
        bool(r["cycle_lengths"]) and all(MIN_CYCLE <= n <= MAX_CYCLE for n in r["cycle_lengths"])
        for r in runs
    ]
    lengths = sorted({n for r in runs for n in r["cycle_lengths"]})
    return _claim(
        "patterns_cycles_3_11",
        "every seed finds periodic patterns, all with cycles of 3 to 11 steps",
        bool(runs) and all(within),
        {"seeds": len(runs), "seeds_that_hold": sum(within), "cycle_lengths": lengths},
    )


def _travelling(runs: list[dict[str, Any]]) -> dict[str, Any]:
    found = sum(r["patterns"] for r in runs)
    travelling = sum(r["travelling_patterns"] for r in runs)
    share = travelling / found if found else None
    return _claim(
        "most_patterns_travel",
        "at least 4 of 6 patterns travel (by open-loop replay)",
        share is not None and share >= TRAVELLING_SHARE,
        {"patterns": found, "travelling": travelling, "share": share},
    )


def _information(pooled: dict[str, Any]) -> dict[str, Any]:
    rho, p_value = pooled.get("spearman_rho"), pooled.get("spearman_p_value")
    return _claim(
        "high_mi_travels_further",
        "patterns of higher sensor-motor MI travel further (Spearman ρ > 0, p < 0.05, pooled)",
        rho is not None and p_value is not None and rho > 0 and p_value < SIGNIFICANCE,
        {"spearman_rho": rho, "p_value": p_value, "patterns": pooled.get("n_patterns", 0)},
    )


def _gaits(runs: list[dict[str, Any]]) -> dict[str, Any]:
    kinds = [kind for r in runs for kind in r.get("gaits", [])]
    counts = {kind: kinds.count(kind) for kind in ("synchronous", "wave", "one-cell")}
    return _claim(
        "synchronous_and_wave",
        "both synchronous and wave gaits are among the patterns (analysis.gaits)",
        counts["synchronous"] > 0 and counts["wave"] > 0,
        counts,
    )


def _learning_beats_control(runs: list[dict[str, Any]]) -> dict[str, Any]:
    pairs = [
        (r["net_travel_mm"], r.get("control_net_travel_mm"))
        for r in runs
        if _number(r.get("control_net_travel_mm"))
    ]
    better = sum(learned > control for learned, control in pairs)
    return _claim(
        "learning_beats_control",
        "learned net travel beats its learning-off control in at least 8 of 10 seeds",
        bool(pairs) and len(pairs) == len(runs) and better >= MOST_SHARE * len(pairs),
        {"seeds_compared": len(pairs), "learning_better": better} if pairs else None,
    )


def _tipi_rises(runs: list[dict[str, Any]]) -> dict[str, Any]:
    rising = [
        _number(r["tipi_first"])
        and _number(r["tipi_last"])
        and r["tipi_last"] > r["tipi_first"]
        and r["tipi_last"] >= 0
        for r in runs
    ]
    flat = [
        _number(r.get("control_tipi_first"))
        and _number(r.get("control_tipi_last"))
        and abs(r["control_tipi_last"] - r["control_tipi_first"]) < FLAT_TIPI_NATS
        for r in runs
    ]
    return _claim(
        "tipi_rises",
        "online TiPI is ≥ 0 and rises (last > first) in at least 8 of 10 seeds, and stays flat "
        f"(within {FLAT_TIPI_NATS} nats) in their controls",
        bool(runs) and sum(rising) >= MOST_SHARE * len(runs) and all(flat),
        {"seeds": len(runs), "rising": sum(rising), "controls_flat": sum(flat)},
    )


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
