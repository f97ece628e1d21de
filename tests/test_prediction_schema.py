"""The prediction tables' schema and the registry of probability sources."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from prcontact.data.predictions import (
    MONITOR_SOURCE,
    SOURCES,
    TABLES,
    check_prediction_columns,
    network_sources,
    source_of,
    validate_predictions,
)
from prcontact.errors import DatasetError
from prcontact.learn.config import TrainingConfig
from prcontact.monitor.config import MonitorConfig
from prcontact.pipeline.compare import compare
from prcontact.safety.families import FAMILIES, GATE_COLUMNS


def predictions(n: int = 4) -> pd.DataFrame:
    """A table with every required column of ``predictions``."""
    table = pd.DataFrame({c.name: np.zeros(n, dtype=float) for c in TABLES["predictions"].columns})
    for c in TABLES["predictions"].columns:
        if c.kind == "int":
            table[c.name] = np.arange(n)
        elif c.kind == "str":
            table[c.name] = "a"
    return table[list(TABLES["predictions"].required)]


def test_a_table_with_the_required_columns_passes():
    validate_predictions(predictions(), "predictions", "p.parquet")
    check_prediction_columns(predictions(), "predictions", "the evaluation")


def test_the_validator_names_a_missing_column_and_the_fix():
    with pytest.raises(DatasetError) as found:
        validate_predictions(predictions().drop(columns="p_chain_1"), "predictions", "p.parquet")
    message = str(found.value)
    assert message.startswith("p.parquet: missing columns ['p_chain_1']")
    assert message.endswith("run prcontact evaluate again")


def test_the_validator_names_a_mistyped_column_required_or_not():
    table = predictions().assign(chain=0.5, unfamiliarity="high")
    with pytest.raises(
        DatasetError,
        match=r"wrong types: chain \(float64, expected int\), "
        r"unfamiliarity \(\w+, expected float\)",
    ):
        validate_predictions(table, "predictions", "p.parquet")
    with pytest.raises(DatasetError, match=r"NaN in required columns: p_clamping \(1 rows\)"):
        validate_predictions(
            predictions().assign(p_clamping=[0.1, np.nan, 0.2, 0.3]), "predictions", "p.parquet"
        )


def test_the_evaluation_side_refuses_a_column_outside_the_schema():
    with pytest.raises(DatasetError, match=r"columns \['p_clamping_new'\] are not in the"):
        check_prediction_columns(predictions().assign(p_clamping_new=0.5), "predictions", "x")
    # a table read back may carry more (compare adds its own)
    validate_predictions(predictions().assign(p_clamping_new=0.5), "predictions", "x")


def test_compare_refuses_predictions_without_a_required_column(tmp_path):
    (tmp_path / "evaluation").mkdir()
    predictions().drop(columns="event_id").to_parquet(
        tmp_path / "evaluation" / "predictions.parquet"
    )
    with pytest.raises(DatasetError, match=r"missing columns \['event_id'\]; run prcontact"):
        compare(tmp_path / "evaluation", tmp_path / "out", n_jobs=1, progress=False)


def test_each_source_has_its_column_spread_and_model_files():
    expected = {
        "paper": ("p_clamping", None, ("contact_type.json",)),
        "ensemble": ("p_clamping_ensemble", "ensemble_std", None),
        "time_course": ("p_clamping_time_course", None, ("contact_type_time_course.json",)),
        "time_course_ensemble": (
            "p_clamping_time_course_ensemble",
            "ensemble_time_course_std",
            (
                "contact_type_time_course_member_1.json",
                "contact_type_time_course_member_2.json",
            ),
        ),
        "temperature": ("p_clamping_temperature", None, None),
    }
    found = {s.name: (s.column, s.spread, s.model_files(2)) for s in SOURCES.values()}
    assert found == expected
    assert [s.name for s in SOURCES.values() if s.on_monitor] == [
        "paper",
        "time_course",
        "time_course_ensemble",
    ]
    assert MONITOR_SOURCE.column == "p_clamping_time_course_ensemble"
    # the monitor (robot side, no pandas) names the default source's files on its own
    members = TrainingConfig().ensemble_members
    assert MonitorConfig().contact_models == MONITOR_SOURCE.model_files(members)
    assert network_sources("contact_type_time_course") == (
        SOURCES["time_course"],
        SOURCES["time_course_ensemble"],
    )
    assert source_of("p_clamping_ensemble") is SOURCES["ensemble"]
    with pytest.raises(KeyError, match="'p_clamping_x' is no probability source's"):
        source_of("p_clamping_x")


def test_every_family_reads_columns_of_the_schema():
    names = {c.name for c in TABLES["predictions"].columns}
    for f in FAMILIES:
        if f.rule != "conformal":  # its p-values are compare's, from the inner predictions
            assert set(f.columns) <= names, f.name
    assert set(GATE_COLUMNS.values()) <= names
