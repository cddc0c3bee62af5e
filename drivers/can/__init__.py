"""The CAN encoding: the shipped DBC file (nerfoot.dbc) and its codec."""
