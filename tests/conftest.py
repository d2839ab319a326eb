"""Suite-wide settings: hypothesis examples have no deadline (the first call of a law compiles it)."""

from hypothesis import settings

settings.register_profile("mavformation", deadline=None, derandomize=True)
settings.load_profile("mavformation")
