"""Validation harness: survey tracks, metrics (Eq. 8), fitting, reports and gap diagnosis."""
