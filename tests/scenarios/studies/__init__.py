"""Tests of gbp_gtsam.scenarios.studies (experiments, cases, statistics, frozen states)."""
