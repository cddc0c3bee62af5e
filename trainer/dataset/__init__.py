"""Stage dataset: labelled synthetic images of the robot for the footprint segmenter.

The robot is rendered (from the trained field, through the `Renderer` interface) at many
floor poses and camera viewpoints, composited over the capture's background plate and
procedural backgrounds with shadows, photometric changes, blur, noise, JPEG and
occlusion; each image is labelled with the footprint projected into it (the full floor
outline, SPEC) and the robot's heading relative to the camera. The capture's own frames,
labelled the same way from the posed frames, are the paper's second variant.
"""
