"""`nerfoot site register`: each camera's floor frame in the site frame (docs/site.md), from
the robot seen by overlapping cameras (its track log) or from floor markers."""
