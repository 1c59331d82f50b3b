"""ContactHandover: robot-to-human handover guided by predicted human contacts."""

__version__ = "0.1.0"
