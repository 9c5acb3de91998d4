"""livedance: listen to music, live or from a file, and make a 3D avatar dance to it on the beat.

Rooms (data flows one way)::

    audio, data  ->  motion  ->  learn  ->  live  ->  sinks
                                      evaluate, cli beside them
"""

__version__ = "0.1.0"

from livedance.errors import LivedanceError  # noqa: E402

__all__ = ["LivedanceError", "__version__"]
