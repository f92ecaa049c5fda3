"""The NumPy reference: the paper in code, one function per concept (NumPy + SciPy only, no torch).

Modules, in dependency order: :mod:`camera` (pinhole geometry), :mod:`warp` (bilinear sampling, view
synthesis, resizing), :mod:`photometric` (SSIM, photometric error, min-reprojection with automasking),
:mod:`smoothness` (edge-aware smoothness), :mod:`objective` (L_depth, L_STC with Algorithm 1's crops,
L_total), :mod:`memory` (reservoir slots, EMA of the context model) and :mod:`metrics` (depth and CL
metrics).
Conventions: ``docs/conventions.md``; deviations from the paper: ``docs/errata.md``.
"""

from minidepthcl.reference import camera, memory, metrics, objective, photometric, smoothness, warp

__all__ = ["camera", "memory", "metrics", "objective", "photometric", "smoothness", "warp"]
