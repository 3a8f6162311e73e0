"""Reading a states artefact: values come out as written; a missing value is one clear error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ferlctl.errors import ArtefactError
from ferlctl.kinematics.states import read_states
from tests.features.helpers import line_states


def test_values_as_written_and_a_missing_value_refused(tmp_path: Path) -> None:
    states = line_states(tmp_path, [np.linspace(0, 1, 5), np.linspace(0.5, 2, 4)], [(None, None)] * 2)
    read = read_states(states)
    assert read.x[:, read.layout.columns.index("ee.x")].tolist() == [*np.linspace(0, 1, 5), *np.linspace(0.5, 2, 4)]
    assert read.trace.tolist() == [0] * 5 + [1] * 4
    assert read.step.tolist() == [*range(5), *range(4)]
    table = pq.read_table(states)
    column = pa.array([None, *np.zeros(8)], pa.float64())
    holed = table.set_column(table.column_names.index("ee.y"), "ee.y", column)
    pq.write_table(holed.replace_schema_metadata(table.schema.metadata), tmp_path / "holed.parquet")
    with pytest.raises(ArtefactError, match=r"holed\.parquet: column ee\.y has missing values"):
        read_states(tmp_path / "holed.parquet")
