"""robopfnn: Phase-Functioned Neural Networks for Dynamixel robots.

The core has two halves and a few shared parts:

- :mod:`robopfnn.pfnn`: the network itself: phase function, network, training, model file,
  numpy runtime, ensembles, export to the original demo's layout;
- :mod:`robopfnn.motion`: motion data: BVH, clips, foot contacts, phase and style labelling,
  PFNN features from clips;
- shared: :mod:`robopfnn.layout` (named feature groups), :mod:`robopfnn.archive` (the on-disk
  container), :mod:`robopfnn.dataset` (training sets), :mod:`robopfnn.controller` (the
  goal-directed controller), :mod:`robopfnn.errors`, the CLI.

Importing this package is cheap and pulls in neither torch nor mujoco; the heavy parts
live in their own modules (``robopfnn.pfnn.training`` needs torch, ``sim`` needs mujoco).
"""

from __future__ import annotations

__version__ = "0.1.0"
