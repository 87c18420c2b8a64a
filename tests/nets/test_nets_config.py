"""Configs: JSON round trip of every profile, refusal of unknown keys and impossible values, and the
registry building the same network from a profile name and from its dict."""

from __future__ import annotations

import dataclasses
import json

import pytest

from app.nets import NETWORKS, build_network, network_config
from app.nets.features import FeatureConfig
from app.nets.mt_tw_smnet import MTTWSMNetConfig
from app.nets.shg_fusion import SHGFusionConfig
from app.nets.side_net import SIDENetConfig

PROFILES = [(name, p) for name, cls in NETWORKS.items() for p in cls.PROFILES]


@pytest.mark.parametrize("name,profile", PROFILES)
def test_round_trip_through_json(name, profile):
    cfg = network_config(name, profile)
    data = json.loads(json.dumps(cfg.to_dict()))
    back = NETWORKS[name].Config.from_dict(data)
    assert back == cfg and hash(back) == hash(cfg)


def test_profiles_include_paper_lite_tiny():
    for cls in NETWORKS.values():
        assert {"paper", "lite", "tiny"} <= set(cls.PROFILES)


def test_unknown_keys_and_names_are_refused():
    data = network_config("shg-fusion", "tiny").to_dict()
    with pytest.raises(ValueError, match="unknown config keys"):
        SHGFusionConfig.from_dict({**data, "max_disp": 16})
    with pytest.raises(ValueError, match="unknown config keys"):
        MTTWSMNetConfig.from_dict({**network_config("mt-tw-smnet", "tiny").to_dict(),
                                   "features": {"stem_chanels": 8}})
    with pytest.raises(KeyError, match="unknown network"):
        build_network("psmnet", "paper")
    with pytest.raises(KeyError, match="no profile"):
        network_config("shg-fusion", "huge")


def test_impossible_values_are_refused():
    with pytest.raises(ValueError, match="maxdisp"):
        MTTWSMNetConfig(maxdisp=100)
    with pytest.raises(ValueError, match="input_multiple"):
        SHGFusionConfig(input_multiple=8)
    with pytest.raises(ValueError, match="needs prior_channel"):
        SIDENetConfig(residual=True)
    with pytest.raises(ValueError, match="volume_groups"):
        MTTWSMNetConfig(volume="gwc", volume_groups=5)
    with pytest.raises(ValueError, match="total stride"):
        FeatureConfig(layer_strides=(1, 1, 1, 1))


def test_dict_and_profile_build_the_same_network():
    cfg = network_config("rgbd-shg-sidenet", "lite")
    a = build_network("rgbd-shg-sidenet", "lite")
    b = build_network("rgbd-shg-sidenet", cfg.to_dict())
    assert a.cfg == b.cfg == cfg
    assert a.state_dict().keys() == b.state_dict().keys()
    # A partial dict keeps the defaults (the paper's values) for what it leaves out.
    partial = build_network("shg-fusion", {"maxdisp": 32, "num_bins": 32})
    assert partial.cfg == dataclasses.replace(SHGFusionConfig(), maxdisp=32, num_bins=32)


def test_lite_profiles_fit_the_parameter_budget():
    for name in NETWORKS:
        net = build_network(name, "lite")
        assert sum(p.numel() for p in net.parameters()) <= 1_500_000, name
