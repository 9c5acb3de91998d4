"""Motion quality figures behave as defined on motions with known properties."""

import numpy as np

from livedance.evaluate.motion_metrics import (
    beat_alignment_score,
    boundary_velocity_ratio,
    foot_skating_ratio,
    kinematic_beats,
    mean_jerk,
)

FPS = 60.0


def _bouncing(beats_s, T, fps=FPS, phase=0.0):
    """Two joints whose speed drops to zero on each beat (a bounce that stops on the beat)."""
    t = np.arange(T) / fps
    ibi = np.median(np.diff(beats_s))
    y = (1 - np.cos(2 * np.pi * (t - beats_s[0] - phase) / ibi)) * 0.05  # speed 0 on beats
    pos = np.zeros((T, 2, 3))
    pos[:, 0, 1] = 1.0 + y
    pos[:, 1, 1] = 0.5 + y
    return pos


def test_bas_high_on_the_beat_low_off_it():
    beats = np.arange(0.5, 9.5, 0.5)
    on = beat_alignment_score(_bouncing(beats, 600), FPS, beats)
    off = beat_alignment_score(_bouncing(beats, 600, phase=0.25 * 0.5), FPS, beats)
    assert on > 0.9 and off < 0.2
    kb = kinematic_beats(_bouncing(beats, 600), FPS)
    assert np.abs(kb[:, None] - beats[None]).min(axis=0).max() < 1.5 / FPS


def test_foot_skating():
    T = 120
    planted = np.zeros((T, 1, 3))
    sliding = np.zeros((T, 1, 3))
    sliding[:, 0, 0] = np.linspace(0, 2, T)  # 1 m/s along the floor
    assert foot_skating_ratio(planted, FPS, [0]) == 0.0
    assert foot_skating_ratio(sliding, FPS, [0]) == 1.0
    lifted = sliding.copy()
    lifted[:, 0, 1] = 0.3  # in the air: sliding does not count
    assert foot_skating_ratio(lifted, FPS, [0], floor=0.0) == 0.0


def test_jerk_zero_for_uniform_motion_and_grows_with_shake():
    T = 100
    lin = np.zeros((T, 1, 3))
    lin[:, 0, 0] = np.arange(T) * 0.01
    assert mean_jerk(lin, FPS) < 1e-6
    shake = lin.copy()
    shake[::2, 0, 1] += 0.001
    assert mean_jerk(shake, FPS) > 100


def test_boundary_velocity_ratio_detects_a_jump():
    T = 600
    t = np.arange(T) / FPS
    a = np.sin(2 * np.pi * t)[:, None] * 0.5
    assert boundary_velocity_ratio(a, FPS, [5.0]) < 1.2
    jumpy = a.copy()
    jumpy[300:] += 0.5
    assert boundary_velocity_ratio(jumpy, FPS, [5.0]) > 3
