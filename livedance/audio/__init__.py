"""Audio: decoding, live input, replay-as-live, MFCC/CSCC features, beats and meter."""

from livedance.audio.io import AudioInfo, audio_info, load_audio, stream_audio

__all__ = ["AudioInfo", "audio_info", "load_audio", "stream_audio"]
# Beat tracking: ``from livedance.audio.beats import OnlineBeatTracker, OfflineBeatTracker``
# (not imported here, to keep ``import livedance.audio`` light).
