"""Stage bundle: ONNX export (fp32, checked against PyTorch), static int8 quantisation,
evaluation on held-out images, the HTML training report, and the nerfoot-bundle/2 folder
(written by `nerfoot.formats.bundle.write_bundle`, the one schema the gateway verifies)."""
