"""Evaluation: the paper's D1/EPE metrics over all pixels, the tele FOV (centre) and the surround."""

from app.evaluation.metrics import MetricAccumulator, evaluate_map, labelled_mask, pixel_errors

__all__ = ["MetricAccumulator", "evaluate_map", "labelled_mask", "pixel_errors"]
