"""The offline pipeline: calibration capture to model bundle (`nerfoot train`).

Modules that need torch import it themselves; importing this package does not.
"""
