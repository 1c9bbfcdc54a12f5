"""The PaCMag coil system: field model, its inverse, and the wrench on the tip magnets."""
