"""Reading the shipped model bundles back (``assets/models/<id>/``, docs/bundle-format.md).

``gan``: the GAN bundle's contract (factors, files, template) and its generator rebuilt from
``decoder.onnx``; ``ort``: ONNX Runtime sessions set up as the Rust runtime runs them. Imported by
evaluation and export alike; depends on the model packages only (corpus <- models <- bundles <-
evaluation <- export / reports / CLIs).
"""
