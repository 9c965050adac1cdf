"""The dataset annotation pipeline (how SHOWMe's ground truth was made), for a user's own RGB-D captures.

Steps, each a module and a ``showme annotate`` subcommand, with files as the interface:

1. :mod:`~showme.annotate.segment`: hand-object masks from the depth band minus the sleeve colour;
2. :mod:`~showme.annotate.track`: robust point-to-plane ICP of the scan to each frame's masked depth,
   the first frame from ``--init`` or a global registration (FPFH + RANSAC, :mod:`showme.geometry.registration`);
3. :mod:`~showme.annotate.refine`: per-frame pose corrections by differentiable volume rendering of
   the scan as a voxel grid (:mod:`~showme.annotate.voxel_scan`);
4. :mod:`~showme.annotate.hand_fit`: a parametric hand (anny, or MANO from the user's own
   ``MANO_RIGHT.pkl``, :mod:`~showme.annotate.hand_models`) registered to the hand part of the scan.

:mod:`~showme.annotate.pipeline` runs them in order and owns where the outputs go.
"""
