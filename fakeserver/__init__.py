"""rcss-fakeserver: a fake rcssserver 19 that presents problems to unmodified agents."""

__version__ = "0.1.0"
