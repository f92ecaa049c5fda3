"""minidepthcl: continual unsupervised monocular depth (the CUDE benchmark and MonoDepthCL, WACV 2024).

* :mod:`minidepthcl.reference` — the paper's equations in plain NumPy (the spec in code);
* :mod:`minidepthcl.ops` — the Torch mirror, same names, proven equal to the reference;
* :mod:`minidepthcl.models`, :mod:`minidepthcl.continual`, :mod:`minidepthcl.data`,
  :mod:`minidepthcl.evaluation`, :mod:`minidepthcl.report` — training and the CUDE protocol;
* :mod:`minidepthcl.testing` — the reference as an oracle for your own code.
"""

__version__ = "0.1.0"
