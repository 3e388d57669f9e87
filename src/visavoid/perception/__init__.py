"""Perception: optical flow of the camera rig (the network's input)."""

from visavoid.perception.optical_flow import (
    FlowConfig,
    FlowField,
    FlowPipeline,
    flow_features,
    mirror_features,
    mirror_field,
    mirror_heading,
)

__all__ = [
    "FlowConfig",
    "FlowField",
    "FlowPipeline",
    "flow_features",
    "mirror_features",
    "mirror_field",
    "mirror_heading",
]
