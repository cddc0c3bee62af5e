"""Camera sources behind one interface (`CameraSource`), picked by name from a registry."""
