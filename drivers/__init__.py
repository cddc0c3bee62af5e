"""Drive-by-wire: the authenticated command protocol, its transports and the robot receiver.

Depends on nothing else in the project and never imports torch.
"""
