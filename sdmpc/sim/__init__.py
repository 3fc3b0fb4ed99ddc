"""Sampled-data closed-loop simulation: CasADi plant integrator, sampling schedules,
uncertainty realisations, :func:`simulate` and :class:`Trajectory`."""
from .integrator import DEFAULT_DENSE_POINTS, PlantIntegrator
from .sampling import ConstantSampling, SamplingSchedule, SequenceSampling, UniformSampling
from .simulate import Simulator, Trajectory, simulate
from .uncertainty import (CallableWeights, FixedVertex, FixedWeights, RandomVertices, Realisation,
                          Uncertainty, check_weights)

__all__ = [
    "simulate", "Simulator", "Trajectory", "PlantIntegrator", "DEFAULT_DENSE_POINTS",
    "SamplingSchedule", "ConstantSampling", "UniformSampling", "SequenceSampling",
    "Uncertainty", "Realisation", "FixedVertex", "FixedWeights", "RandomVertices", "CallableWeights",
    "check_weights",
]
