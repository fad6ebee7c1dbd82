"""StepEncoder.transform: the bytes of uas_transform's FrameTransform model, for every cell and any time."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.area.clock import default_view
from missionlog.area.scenario import load_scenario
from missionlog.area.terrain import view_frame
from missionlog.log import topics
from missionlog.log.schemas.foxglove import FrameTransform, uas_transform
from missionlog.log.writer import FiniteJson
from missionlog.mission.step_json import StepEncoder

SC = load_scenario("walker-ranch")


def test_every_cell_gives_the_models_bytes() -> None:
    view = default_view(SC)
    enc = StepEncoder(SC, view)
    rows, cols = SC.grid.shape
    for r in range(rows):
        for c in range(cols):
            t = 1_694_534_400_000_000_000 + (r * cols + c) * 1_234_567_891
            topic, model, data = enc.transform((r, c), t)
            assert (topic, model, type(data)) == (topics.UAS_TRANSFORM, FrameTransform, FiniteJson)
            assert data == uas_transform(SC, view, (r, c), t).model_dump_json().encode()


@settings(max_examples=80, deadline=None)
@given(row=st.integers(0, 43), col=st.integers(0, 58), time_ns=st.integers(0, 2**63 - 1),
       agl=st.none() | st.floats(0.0, 5000.0), cell=st.none() | st.floats(0.01, 1e5))
def test_any_view_and_time_give_the_models_bytes(row: int, col: int, time_ns: int, agl: float | None,
                                                 cell: float | None) -> None:
    """Other heights (none: z 0.0), other ground cell sizes (none: the legacy view), any stamp."""
    view = view_frame(SC.grid, SC.elevation_m, ground_cell_size=cell, agl_m=agl)
    got = StepEncoder(SC, view).transform((row, col), time_ns)[2]
    assert got == uas_transform(SC, view, (row, col), time_ns).model_dump_json().encode()
    assert FrameTransform.model_validate_json(got).timestamp.sec == time_ns // 1_000_000_000
