"""The networks: ResNet encoders (torchvision layout), monodepth2's depth/pose decoders, learned intrinsics.

>>> from minidepthcl.models import DepthPoseModel
>>> model = DepthPoseModel.from_config("tiny")  # or "smoke", "paper", or a ModelConfig
"""

from minidepthcl.models.build import DepthPoseModel, build_models
from minidepthcl.models.depth import DEPTH_INPUT_MIN, DEPTH_INPUT_MULTIPLE, DepthDecoder, DepthNet
from minidepthcl.models.intrinsics import IntrinsicsHead
from minidepthcl.models.pose import PAIR_ORDERS, PoseDecoder, PoseNet, PoseOutput, PosePrediction
from minidepthcl.models.presets import PRESETS, ModelConfig, get_preset
from minidepthcl.models.resnet import ResNetEncoder

__all__ = [
    "DEPTH_INPUT_MIN",
    "DEPTH_INPUT_MULTIPLE",
    "PAIR_ORDERS",
    "PRESETS",
    "DepthDecoder",
    "DepthNet",
    "DepthPoseModel",
    "IntrinsicsHead",
    "ModelConfig",
    "PoseDecoder",
    "PoseNet",
    "PoseOutput",
    "PosePrediction",
    "ResNetEncoder",
    "build_models",
    "get_preset",
]
