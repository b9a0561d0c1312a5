"""Scan simulator: raw depth-camera scans and 4D scan sequences rendered from ICT faces, with exact
ground truth, for the registration benchmark (issue 25, thesis ch. 4).

Modules (model frame = ICT millimetres minus the template centroid: +y up, +z out of the face):

* ``ply``: binary little-endian / ASCII PLY reading and writing (vertices + triangle lists);
* ``scanner_frames``: the scanner's axis conventions and length units (model frame -> scan frame);
* ``heads``: full ICT heads (face, ears, neck, back of head, eyeballs, mouth interior, teeth) of
  corpus identities with their 53 deformation-transferred ARKit units;
* ``depth_camera``: pinhole z-buffer rasteriser and back-projection of a depth image to a grid mesh
  with depth-discontinuity cuts;
* ``clutter``: hair, shoulders, clothing, occluders and a box (scan geometry that is not face);
* ``trajectories``: expression, speech and head-motion trajectories of sequences;
* ``simulate``: one scan from a face + settings, and the benchmark set on disk
  (``python -m mien_training.scans.simulate --out DIR``).
"""
