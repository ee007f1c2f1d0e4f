"""Transfer-system nonlinearities of the mujoco plant's command path, for either leg actuator
(``transfer.delay_jitter``, ``delay_drift``, ``rate_limit``, ``dead_band``, ``backlash``).

Each control step, in this order (bench/plants/mujoco_plant.py):

1. :func:`current_delays`: the transport delay of DOF i is
   d_i(k) = clip(d_i + j(k) + round(D sin(2 pi k DT / T)), 0, d_max), with j(k) a uniform whole
   number in [-J, J] drawn for all DOFs at once from a seeded splitmix64 stream (J =
   ``delay_jitter``; D, T = ``delay_drift``, ``delay_drift_period``);
2. the delayed pose -> leg setpoints by inverse kinematics and the stroke clamp (unchanged);
3. :func:`leg_setpoints`, per leg setpoint s: a rate limit |s_k - s_k-1| <= r DT; a dead zone
   about the neutral length, 0 for |s| <= b, s - b sign(s) beyond; play (backlash) of
   half-width c: the output y moves only once s has moved c past it, y = s -+ c.

With every knob at its default (0, 0, off, 0, 0) the plant takes its original command path.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: splitmix64 constants (Steele, Lea, Flood, "Fast splittable pseudorandom number generators",
#: OOPSLA 2014).
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


def seed_state(seed: int) -> np.ndarray:
    """The jitter stream's state (1,) uint64 for ``seed`` (independent of the sensors' streams)."""
    word = np.random.SeedSequence(seed, spawn_key=(0x7D,)).generate_state(1, np.uint64)
    return word.astype(np.uint64)


@numba.njit(cache=True, nogil=True)
def _next_u64(state):
    z = state[0] + _GAMMA
    state[0] = z
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True, nogil=True)
def uniform_int(state, low, high):
    """A whole number uniform in [low, high] from the splitmix64 stream ``state``."""
    span = np.uint64(high - low + 1)
    return low + np.int64(_next_u64(state) % span)


@numba.njit(cache=True, nogil=True)
def current_delays(k, delays, out, jitter, drift, drift_period_steps, state, max_delay):
    """Step 1: the delays of control step k into ``out`` (6,) (see the module docstring)."""
    offset = 0
    if jitter > 0:
        offset += uniform_int(state, -jitter, jitter)
    if drift > 0.0:
        offset += int(round(drift * math.sin(2.0 * math.pi * k / drift_period_steps)))
    for i in range(delays.shape[0]):
        d = delays[i] + offset
        out[i] = 0 if d < 0 else (max_delay if d > max_delay else d)


@numba.njit(cache=True, nogil=True)
def leg_setpoints(ext, rate_state, play_state, rate_step, dead_band, backlash):
    """Step 3 on the leg setpoints ``ext`` (6,), in place; ``rate_step`` = rate limit x DT (inf:
    off); ``rate_state``, ``play_state`` (6,) hold the last rate-limited and played outputs."""
    for j in range(ext.shape[0]):
        s = ext[j]
        last = rate_state[j]
        if s > last + rate_step:
            s = last + rate_step
        elif s < last - rate_step:
            s = last - rate_step
        rate_state[j] = s
        if s > dead_band:
            s -= dead_band
        elif s < -dead_band:
            s += dead_band
        else:
            s = 0.0
        y = play_state[j]
        if s > y + backlash:
            y = s - backlash
        elif s < y - backlash:
            y = s + backlash
        play_state[j] = y
        ext[j] = y
