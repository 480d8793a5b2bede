"""Analytic elbow-circle IK (seed 003, Appendix B), joint-angle extraction and numeric refinement."""

from kinretarget.ik.geometry import ArmGeometry
from kinretarget.ik.refine import DampedLeastSquares, PinocchioDampedLeastSquares, Refiner
from kinretarget.ik.solution import ArmSolution, Status

__all__ = [
    "ArmGeometry",
    "ArmSolution",
    "DampedLeastSquares",
    "PinocchioDampedLeastSquares",
    "Refiner",
    "Status",
]
