"""Shaded mannequin renderer of a skeleton (moderngl), headless (EGL) or in a pygame window.

The skeleton is generic: ``parents`` (``(n_joints,)`` ints, −1 for the root) and, per frame,
joint world positions ``(n_joints, 3)`` in metres with Y up.  Optional joint ``names`` let the
renderer recognise body parts and give them sensible radii, a torso volume, a head with a nose
showing where the dancer faces, and feet with a floor-contact cue.

The package's modules (under ``livedance.sinks.render``):

* ``body`` — which joint is which body part (:func:`classify_joints`), the look
  (:class:`AvatarStyle`) and the primitives made from the joints (:class:`BodyLayout`,
  :func:`build_layout`);
* ``glmath`` — the capsule mesh, projection and view matrices (:func:`perspective`,
  :func:`orthographic`, :func:`look_at`) and the orbit :class:`Camera`;
* ``scene`` — per-frame view-projection, lights, shadow view and the feet's contact cue;
* ``renderer`` — :class:`AvatarRenderer` and :func:`create_headless_context`, with
  ``figurebox`` (the figure's anti-aliased box), ``images`` (caption text, PNG files) and
  ``shaders`` (the GLSL sources);
* ``window`` — :class:`AvatarWindow`, the interactive pygame window (pygame is imported only
  when one opens).

Headless rendering uses an EGL context (``libegl1``, ``libgl1-mesa-dri`` on Debian/Ubuntu);
:class:`AvatarWindow` needs a display (``xvfb-run`` works).

>>> r = AvatarRenderer(parents, names, size=(1280, 720))            # doctest: +SKIP
>>> rgb = r.render(positions, caption="fig 3  beat 2")               # (720, 1280, 3) uint8
"""

from livedance.sinks.render.body import (
    CATEGORIES,
    AvatarStyle,
    BodyLayout,
    build_layout,
    classify_joints,
)
from livedance.sinks.render.glmath import Camera, capsule_mesh, look_at, orthographic, perspective
from livedance.sinks.render.renderer import AvatarRenderer, create_headless_context
from livedance.sinks.render.window import AvatarWindow

__all__ = [
    "CATEGORIES",
    "AvatarRenderer",
    "AvatarStyle",
    "AvatarWindow",
    "BodyLayout",
    "Camera",
    "build_layout",
    "capsule_mesh",
    "classify_joints",
    "create_headless_context",
    "look_at",
    "orthographic",
    "perspective",
]
