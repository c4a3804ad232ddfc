"""A second reach-to-grasp generator: preshaped reaches, to check that a result is not a property of the first.

The built-in motions (:func:`gphdm.datasets.hand_grasps.reach_to_grasp`, docs/math.md Sec. 7) move each joint
group along a delayed, warped minimum-jerk profile, from a resting pose jittered by 0.03 rad, with white
noise of 1e-3 rad, in 30 to 40 samples. The models and the paper's criteria were designed and measured on
those. This generator differs in each of these, the way recorded human reaches differ from them:

- **timing**: each joint group's progress from rest to grasp is a regularized incomplete beta function
  ``I(tau; a, b)`` with ``a < b`` after a delay of at most 0.1 of the motion: a skewed bell of speed that
  peaks at 0.21-0.52 of the motion and decelerates long (the minimum-jerk bell is symmetric); 25 to 50
  samples per motion;
- **a preshape**: the fingers' flexion joints (not the palm's) open and close onto the grasp, an opening of
  0.1-0.3 rad (less where the joint's lower limit is nearer) that peaks at 55-70 % of the motion, on top of
  the progress towards the grasp (the grip-aperture overshoot of human grasping): the path in joint space
  is not a straight line from rest to grasp, and the fingers close fast at the end;
- **start**: a resting pose per motion around a partly closed hand (a third of the way from the built-in
  rest to the recorded poses' median), jittered by 0.06 rad (within the joint limits);
- **noise**: temporally correlated (first-order autoregressive, coefficient 0.9), 2e-3 rad standard
  deviation, where the built-in noise is white.

:func:`gphdm.datasets.poses.preshaped_from_grasp_poses` makes a dataset of them towards recorded grasp poses.
"""

from __future__ import annotations

import re
from typing import Sequence

import numpy as np
from scipy.special import betainc

__all__ = ["preshaped_reach", "preshaped_motions", "flexion_joints", "preshaped_rest"]

_SHAPE_A = (1.8, 2.6)      # range of the beta profile's first shape parameter (per joint group)
_SHAPE_B = (2.8, 4.0)      # ... and its second (a < b: the speed peaks early)
_MAX_DELAY = 0.1           # largest start delay of a joint group, as a fraction of the motion
_APERTURE = (0.1, 0.3)     # range of the preshape's opening of the flexion joints (radians)
_APERTURE_PEAK = (0.55, 0.7)  # range of the time of the largest opening, as a fraction of the motion
_REST_TOWARDS_MEDIAN = 1.0 / 3.0  # the resting pose: this fraction of the way to the poses' median
_REST_JITTER = 0.06        # std of the per-motion change of the resting pose (radians)
_NOISE = 2e-3              # stationary std of the correlated noise (radians)
_NOISE_AR = 0.9            # its lag-one autoregressive coefficient
_SAMPLES = (25, 50)        # samples per motion (both included)

_FLEXION = re.compile(r"^(?:Right|Left)?FingerJoint\d[1-3]y")


def flexion_joints(joint_names: Sequence[str]) -> np.ndarray:
    """Boolean mask of the fingers' flexion joints (``RightFingerJoint<finger><1-3>y...``): the joints a
    preshape opens (not the palm's ``...40y``, ``...50y``)."""
    return np.array([bool(_FLEXION.match(name)) for name in joint_names])


def preshaped_rest(rest: np.ndarray, poses: np.ndarray, rng: np.random.Generator, lower=None, upper=None) -> np.ndarray:
    """A per-motion resting pose: a third of the way from ``rest`` to the median of ``poses``, jittered, and
    clipped to ``[lower, upper]`` when limits are given."""
    base = rest + _REST_TOWARDS_MEDIAN * (np.median(poses, axis=0) - rest)
    pose = base + _REST_JITTER * rng.standard_normal(rest.shape)
    return pose if lower is None else np.clip(pose, lower, upper)


def _correlated_noise(n_samples: int, n_joints: int, rng: np.random.Generator) -> np.ndarray:
    """``[n_samples, n_joints]`` stationary AR(1) noise of std :data:`_NOISE`, coefficient :data:`_NOISE_AR`."""
    innovation = np.sqrt(1.0 - _NOISE_AR ** 2)
    noise = np.empty((n_samples, n_joints))
    noise[0] = rng.standard_normal(n_joints)
    for t in range(1, n_samples):
        noise[t] = _NOISE_AR * noise[t - 1] + innovation * rng.standard_normal(n_joints)
    return _NOISE * noise


def preshaped_reach(rest: np.ndarray, goal: np.ndarray, groups: np.ndarray, flexion: np.ndarray,
                    n_samples: int, rng: np.random.Generator, lower: np.ndarray | None = None) -> np.ndarray:
    """One motion ``[n_samples, Dy]`` from ``rest`` to ``goal``: per joint group (``groups``, as
    :func:`gphdm.datasets.hand_grasps.joint_groups`) a delayed beta-profile progress, the ``flexion``
    joints opened and closed by a preshape bump, and correlated noise (the module's docstring). With
    ``lower`` (joint limits, ``-inf`` where there is none) a joint opens at most to its limit."""
    unique, group_index = np.unique(groups, return_inverse=True)
    tau = np.linspace(0.0, 1.0, n_samples)[:, None]
    k = len(unique)
    delay = rng.uniform(0.0, _MAX_DELAY, k)
    a, b = rng.uniform(*_SHAPE_A, k), rng.uniform(*_SHAPE_B, k)
    progress = betainc(a, b, np.clip((tau - delay) / (1.0 - delay), 0.0, 1.0))[:, group_index]
    # the aperture bump: sin^2(pi tau^p), zero at both ends, largest at tau = 0.5^(1/p)
    peak = rng.uniform(*_APERTURE_PEAK)
    bump = np.sin(np.pi * tau[:, 0] ** (np.log(0.5) / np.log(peak))) ** 2
    opening = rng.uniform(*_APERTURE) * flexion
    if lower is not None:
        opening = np.clip(opening, 0.0, np.maximum(np.minimum(rest, goal) - lower, 0.0))
    motion = rest + progress * (goal - rest) - bump[:, None] * opening
    return motion + _correlated_noise(n_samples, len(rest), rng)


def preshaped_motions(rests_goals: Sequence[tuple[np.ndarray, np.ndarray]], groups: np.ndarray,
                      flexion: np.ndarray, rng: np.random.Generator, lower: np.ndarray | None = None) -> list[np.ndarray]:
    """Preshaped reaches for a list of (rest, goal) poses, 25 to 50 samples each (``lower``: as
    :func:`preshaped_reach`)."""
    motions = []
    for rest, goal in rests_goals:
        n_samples = int(rng.integers(_SAMPLES[0], _SAMPLES[1] + 1))
        motions.append(preshaped_reach(rest, goal, groups, flexion, n_samples, rng, lower))
    return motions
