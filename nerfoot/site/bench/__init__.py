"""`nerfoot bench site`: several gateway processes, synthetic cameras and robot receivers on
one zenoh network on 127.0.0.1 (docs/site.md, "Scale")."""
