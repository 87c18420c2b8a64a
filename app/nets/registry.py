"""The networks by their model-store names, and how to build one from a profile or a stored config.

Names match :mod:`app.inference.modes` (``MT_TW_SMNET``, ``RGBD_SIDENET``, ``SHG_FUSION``). Every
network class carries its frozen ``Config`` dataclass and its named ``PROFILES``; no class is ever
looked up by a string taken from a config file.
"""

from __future__ import annotations

from typing import Any

from torch import nn

from app.inference.modes import MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION
from app.nets.mt_tw_smnet import MTTWSMNet
from app.nets.shg_fusion import SHGFusion
from app.nets.side_net import SIDENet

NETWORKS: dict[str, type[MTTWSMNet] | type[SIDENet] | type[SHGFusion]] = {
    MT_TW_SMNET: MTTWSMNet,
    RGBD_SIDENET: SIDENet,
    SHG_FUSION: SHGFusion,
}


def _network(name: str) -> type[MTTWSMNet] | type[SIDENet] | type[SHGFusion]:
    try:
        return NETWORKS[name]
    except KeyError:
        raise KeyError(f"unknown network {name!r}; known: {sorted(NETWORKS)}") from None


def network_config(name: str, profile: str) -> Any:
    """The frozen config of a named profile ("paper", "lite", "tiny") of network ``name``."""
    cls = _network(name)
    try:
        return cls.PROFILES[profile]
    except KeyError:
        raise KeyError(f"{name} has no profile {profile!r}; known: {sorted(cls.PROFILES)}") from None


def build_network(name: str, config: dict[str, Any] | str) -> nn.Module:
    """Build network ``name`` from a profile name or a config dict (``Config.to_dict()`` output, e.g.
    a model store's ``config.json``). Weights are freshly initialised; loading is the caller's job."""
    cls = _network(name)
    cfg = network_config(name, config) if isinstance(config, str) else cls.Config.from_dict(config)
    return cls.from_config(cfg)  # type: ignore[arg-type]


__all__ = ["NETWORKS", "build_network", "network_config"]
