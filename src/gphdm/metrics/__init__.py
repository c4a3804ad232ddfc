"""The paper's Table I metrics (docs/math.md Sec. 6): stress, mean squared jerk (MSJ) and reconstruction MSE;
the quality figures of a generated motion (:func:`motion_quality`, the claims of Sec. V-B)."""

from gphdm.metrics.core import evaluate, mean_squared_jerk, reconstruction_errors, stress_values
from gphdm.metrics.quality import QUALITY_FIELDS, class_poses, dtw_distance, motion_quality
from gphdm.metrics.summaries import class_distance_matrices, class_pose, format_mean_spread, motion_summary

__all__ = ["evaluate", "mean_squared_jerk", "reconstruction_errors", "stress_values", "class_distance_matrices",
           "class_pose", "motion_summary", "motion_quality", "class_poses", "dtw_distance", "QUALITY_FIELDS",
           "format_mean_spread"]
