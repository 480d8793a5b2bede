"""Whole-body retargeting (issue 19): legs, pelvis, feet on the ground, on the machinery of the arms."""
