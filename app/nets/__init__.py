"""The networks of TW-SMNet (PyTorch): shared blocks, cost volumes, MT-TW-SMNet / TW-SMNet(W),
(RGBD-)SHG-SIDENet, SHG-Fusion, their typed outputs and the registry that builds them by name."""

from app.nets.outputs import MTOutput, NetOutput
from app.nets.registry import NETWORKS, build_network, network_config

__all__ = ["MTOutput", "NetOutput", "NETWORKS", "build_network", "network_config"]
