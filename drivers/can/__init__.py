"""The CAN backend: the shipped DBC file (nerfoot.dbc), its codec and the transport."""
