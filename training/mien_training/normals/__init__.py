"""Face normals from one photo (issue 26 / thesis ch. 6): the data, the network, its baselines.

Real image/normal pairs from the Extended Yale Face Database B:

* ``yaleb``: the cropped Yale B release on disk -- subjects, images, their light directions as unit
  vectors in mien's camera frame (x to the image's right, y up in the image, z toward the viewer), and the
  check of the azimuth sign against the images;
* ``photometric_stereo``: robust Lambertian photometric stereo over one subject's images: the ground-truth
  normal map, albedo, face mask and residual;
* ``split``: the fixed train/validation split by subject;
* ``dataset``: the paired data set (image, light, normals, mask) over a subject list, with the
  photometric-stereo results cached under ``training/runs/normals/yaleb_ps/``;
* ``real_pairs``: those pairs cropped as the app crops a photo (docs/face-normals.md), cached.

Synthetic pairs and the network:

* ``synthetic``: corpus heads rendered as photos with exact normals; ``synthetic_cache``: a fixed,
  resumable set of them on disk;
* ``network``: the cross-modal network of §6.2 with deactivable skip connections (and the ablation's
  skip modes); ``train``: its resumable training (eq. 6.1, 6.2, one data type per batch);
* ``predict``: a photo's normal map from a trained network through the app's crop;
* ``coarse_face``: the landmark-fitted ICT face and its normals (a baseline).

Arrays are in image order (row 0 is the top of the image, column 0 its left); vectors (normals, lights)
are in the camera frame above, so a normal's y component is positive where the surface faces up in the
image, although the array's row index grows downward.

Data credit (research use): the Extended Yale Face Database B; A. S. Georghiades, P. N. Belhumeur,
D. J. Kriegman, "From Few to Many: Illumination Cone Models for Face Recognition under Variable Lighting
and Pose", IEEE TPAMI 23(6), 2001; K.-C. Lee, J. Ho, D. Kriegman, "Acquiring Linear Subspaces for Face
Recognition under Variable Lighting", IEEE TPAMI 27(5), 2005.
"""
