"""control.observer: it predicts with the FxLMS's own table, so a controller whose model
is deliberately wrong (a path error) is refused rather than shown without its error."""

from __future__ import annotations

import pytest

from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
from gear_whine_ros.control.observer import Observer
from gear_whine_ros.core.errors import ParameterError
from tests.control.test_fxlms import DT, MESH_HZ, TEETH, table


@pytest.mark.parametrize("error", [dict(path_gain_error=1.5), dict(path_phase_error=-20.0)])
def test_an_erred_model_is_refused(error: dict) -> None:
    controller = FxlmsController(FxlmsConfig(**error), table(), DT, TEETH, MESH_HZ)
    with pytest.raises(ParameterError, match="path_gain_error and path_phase_error"):
        Observer(controller)


def test_the_identified_model_is_observed() -> None:
    Observer(FxlmsController(FxlmsConfig(), table(), DT, TEETH, MESH_HZ))
