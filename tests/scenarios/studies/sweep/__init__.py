"""Tests of gbp_gtsam.scenarios.studies.sweep (cases, the folder, executors, tables, progress)."""
