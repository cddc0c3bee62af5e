"""Stage segmenter: a small encoder-decoder CNN for the footprint mask and the heading.

`model` defines the network, `train` fits it on stage dataset's images, `export` writes
the fp32 ONNX model and checks it against PyTorch, `quantize` makes the static int8 QDQ
model, and `infer` runs either model in onnxruntime the way a gateway does (no torch).
"""
