"""The completion's settings: nonsense refused, old records read as they were made."""

import pytest

from app.dataclass_io import config_to_dict
from app.errors import InvalidInput
from app.fusion.completion import CompletionConfig, PlaneConfig, StreetConfig, completion_from_record


def test_config_refuses_nonsense():
    with pytest.raises(InvalidInput):
        CompletionConfig(method="magic")
    with pytest.raises(InvalidInput):
        PlaneConfig(quantile=0.0)


def test_completion_records_without_street_sides_read_as_made_without_them():
    old = config_to_dict(CompletionConfig())
    del old["planes"]["street"]
    assert completion_from_record(old).planes.street.enabled is False
    first_street = config_to_dict(CompletionConfig())
    for added in ("hidden_strip", "smooth_rows"):
        del first_street["planes"]["street"][added]
    street = completion_from_record(first_street).planes.street
    assert street.enabled is True and street.hidden_strip is False and street.smooth_rows == 0.0
    assert completion_from_record(config_to_dict(CompletionConfig())) == CompletionConfig()
    with pytest.raises(InvalidInput):
        StreetConfig(horizon=(0.8, 0.2))
