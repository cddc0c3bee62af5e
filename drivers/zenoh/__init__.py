"""The zenoh backend: the wire frame (drivers/wire.py) on `nerfoot/<robot>/...` key expressions."""
