"""Scoring odometry methods on recordings: per-sequence records, tables, JSON and plots."""
