"""rpr_arm: the distribution's own namespace; it holds the test kit, rpr_arm.testing (a pytest plugin)."""
