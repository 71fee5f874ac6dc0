"""Scenarios: a flight plan, a fault schedule and what the stack must achieve; run and scored.

``ftcstack scenario NAME`` runs ``configs/scenarios/NAME.yaml`` in lockstep (deterministic for
a seed) and scores it; ``ftcstack campaign`` runs a set of scenarios over seeds into one table.
The package: :mod:`.schema` (the file format, its validated dataclasses and the loader),
:mod:`.pilot` (the plan pilot), :mod:`.scoring` (the trace, fault scoring, deviation and
battery metrics, checks), :mod:`.runner` (``run_scenario`` and the result), :mod:`.campaign`
(campaigns, their tables and the progress line).
"""

from __future__ import annotations

from ftcstack.harness.scenario.campaign import (CAMPAIGN_COLUMNS, campaign_row, campaign_table_csv,
                                                campaign_table_markdown, parse_seeds, progress_bar,
                                                run_campaign)
from ftcstack.harness.scenario.pilot import PlanPilot, StepRecord
from ftcstack.harness.scenario.runner import LANDING_GRACE_S, ScenarioResult, run_scenario
from ftcstack.harness.scenario.schema import (LOOP_STEPS, OVERRIDE_ALIASES, STEP_KINDS,
                                              BatteryScenario, ExpectConfig, FaultEntry, GustConfig,
                                              PlanStep, Scenario, ScenarioConfig, WindScenario,
                                              WorldScenario, apply_airframe_overrides, list_scenarios,
                                              load_scenario, scenario_path, scenarios_dir,
                                              world_from_scenario)
from ftcstack.harness.scenario.scoring import (BASELINE_S, FALSE_ALARM_GRACE_S, SENSOR_NAMES, Check,
                                               FaultOutcome, ScenarioTrace, TraceRecorder,
                                               battery_metrics, deviation_metrics, evaluate,
                                               false_alarms, fault_unit, is_battery_scenario, score,
                                               score_faults, touchdown_speed, true_effectiveness)

__all__ = [
    "BASELINE_S", "CAMPAIGN_COLUMNS", "FALSE_ALARM_GRACE_S", "LANDING_GRACE_S", "LOOP_STEPS",
    "OVERRIDE_ALIASES", "SENSOR_NAMES", "STEP_KINDS", "BatteryScenario", "Check", "ExpectConfig",
    "FaultEntry", "FaultOutcome", "GustConfig", "PlanPilot", "PlanStep", "Scenario",
    "ScenarioConfig", "ScenarioResult", "ScenarioTrace", "StepRecord", "TraceRecorder",
    "WindScenario", "WorldScenario", "apply_airframe_overrides", "battery_metrics",
    "campaign_row", "campaign_table_csv", "campaign_table_markdown", "deviation_metrics",
    "evaluate", "false_alarms", "fault_unit", "is_battery_scenario", "list_scenarios",
    "load_scenario", "parse_seeds", "progress_bar", "run_campaign", "run_scenario",
    "scenario_path", "scenarios_dir", "score", "score_faults", "touchdown_speed",
    "true_effectiveness", "world_from_scenario",
]
