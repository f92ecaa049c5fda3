"""Build the networks from a :class:`ModelConfig`; :class:`DepthPoseModel`, the unit the CL methods copy.

The paper's working model (WM) and context model (CM) are two :class:`DepthPoseModel` instances; the EMA runs
over its ``state_dict`` (depth, pose and, when enabled, the intrinsics head, BN statistics included).
"""

from __future__ import annotations

import torch
from torch import nn

from minidepthcl.models.depth import DepthDecoder, DepthNet
from minidepthcl.models.pose import PoseNet, PosePrediction
from minidepthcl.models.presets import ModelConfig, get_preset
from minidepthcl.models.pretrained import load_pretrained
from minidepthcl.models.resnet import ResNetEncoder


def _resolve(cfg: ModelConfig | str) -> ModelConfig:
    return get_preset(cfg) if isinstance(cfg, str) else cfg


def build_models(cfg: ModelConfig | str) -> tuple[DepthNet, PoseNet]:
    """The depth and pose networks of a configuration (or of a preset name).

    >>> depth, pose = build_models("smoke")
    >>> type(depth).__name__, type(pose).__name__
    ('DepthNet', 'PoseNet')
    """
    cfg = _resolve(cfg)
    encoder = ResNetEncoder(cfg.num_layers, cfg.width, num_input_images=1, norm=cfg.norm)
    decoder = DepthDecoder(
        encoder.num_ch_enc, cfg.decoder_width, scales=4, init_depth=cfg.init_depth,
        min_depth=cfg.min_depth, max_depth=cfg.max_depth,
    )  # fmt: skip
    pose = PoseNet(
        cfg.pose_num_layers,
        cfg.pose_width,
        rotation_scale=cfg.rotation_scale,
        translation_scale=cfg.translation_scale,
        pair_order=cfg.pair_order,
        invert_past=cfg.invert_past,
        zero_init=cfg.zero_init,
        learn_intrinsics=cfg.learn_intrinsics,
        intrinsics_init=cfg.intrinsics_init,
        norm=cfg.norm,
    )
    return DepthNet(encoder, decoder), pose


class DepthPoseModel(nn.Module):
    """Depth network + pose network (+ intrinsics head inside the pose network).

    Args:
        depth: the depth network.
        pose: the pose network.
        config: the configuration they were built from (kept for checkpoints and reports), if any.

    >>> model = DepthPoseModel.from_config("smoke")
    >>> disps = model.forward_depth(torch.rand(1, 3, 48, 160))
    >>> T, K = model.forward_pose(torch.rand(1, 3, 48, 160), torch.rand(1, 2, 3, 48, 160))
    >>> len(disps), tuple(T.shape), K
    (4, (1, 2, 4, 4), None)
    """

    def __init__(self, depth: DepthNet, pose: PoseNet, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.depth = depth
        self.pose = pose
        self.config = config

    @classmethod
    def from_config(cls, cfg: ModelConfig | str) -> DepthPoseModel:
        """Build from a :class:`ModelConfig` or a preset name (loading ``cfg.pretrained`` weights if set)."""
        cfg = _resolve(cfg)
        model = cls(*build_models(cfg), config=cfg)
        if cfg.pretrained:
            load_pretrained(model, cfg, cfg.pretrained, cfg.pretrained_parts)
        return model

    def forward_depth(self, images: torch.Tensor) -> list[torch.Tensor]:
        """``DepthNet.forward``: ``(B, 3, H, W)`` -> 4 sigmoid disparities ``(B, 1, H / 2^s, W / 2^s)``."""
        return self.depth(images)

    def forward_pose(self, target: torch.Tensor, sources: torch.Tensor) -> PosePrediction:
        """``PoseNet.predict_transforms``: ``(B, 3, H, W), (B, S, 3, H, W) -> (T (B, S, 4, 4), K | None)``."""
        return self.pose.predict_transforms(target, sources)

    def forward(
        self, target: torch.Tensor, sources: torch.Tensor
    ) -> tuple[list[torch.Tensor], PosePrediction]:
        """Both: ``(forward_depth(target), forward_pose(target, sources))``."""
        return self.forward_depth(target), self.forward_pose(target, sources)
