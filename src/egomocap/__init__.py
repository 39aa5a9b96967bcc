"""egomocap: 4D capture of the second person in egocentric video, grounded in the SfM scene."""

__version__ = "0.1.0"
