"""``livedance devices``: the audio inputs PortAudio can open."""

from __future__ import annotations

from livedance.audio.live import list_input_devices
from livedance.cli import add_command


def register(sub):
    p = add_command(sub, "devices",
                    example="livedance devices",
                    description="List the sound-card inputs livedance can listen to; pass the "
                                "index or name to the live commands with --device.")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    devs = list_input_devices()
    if not devs:
        print("no audio input devices found")
        return 1
    for d in devs:
        mark = "*" if d["default"] else " "
        print(f"{mark} {d['index']:3d}  {d['name']}  ({d['channels']} ch, "
              f"{d['default_samplerate']:.0f} Hz)")
    return 0
