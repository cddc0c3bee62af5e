"""Perception: segmenter (onnxruntime), mask-to-pose fit, per-robot tracker, best view."""
