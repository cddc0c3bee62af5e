"""Stage masks: a robot silhouette per frame, seeded by the capture's boxes.

The default backend (`classic`) needs no downloaded weights: a background model of the
static scene, a shadow-aware difference image and box-seeded GrabCut, then temporal
consistency across frames. `sam` uses Segment Anything when pointed at a checkpoint file.
"""
