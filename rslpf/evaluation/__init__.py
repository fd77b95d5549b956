"""Evaluation: errors against ground truth, per-frame localisation runs, and figures."""
