"""External expression classifier for the expression-transfer metric (thesis §3.4.3):
orthographic normal-map renders of meshes and a small CNN over the 7 emotion classes."""
