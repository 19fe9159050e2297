"""What the ego camera sees of the night: the dark sky and the hidden ambient fill (``sky``,
``fill``), the photon-to-8-bit sensor (``sensor``, ``isp``) and lens glare (``lens_glare``)."""
