"""Transport backends, one module each, registered by name in `drivers.transport.TRANSPORTS`."""
