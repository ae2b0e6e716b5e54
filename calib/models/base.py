"""The interface every steering geometry implements.

A model turns joint positions at the start and end of a step into the body-frame
increment (dx, dy, dtheta) of the robot frame over that step, vectorised over steps.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping

import numpy as np

from contract.params import ModelParams, ParameterInfo

Increments = tuple[np.ndarray, np.ndarray, np.ndarray]


class KinematicModel(ABC):
    """Maps joint increments and parameters to body-frame increments.

    ``params`` (from ``contract.params``) names the model, its joint roles and parameters.
    """

    model_params: ModelParams

    @property
    def name(self) -> str:
        return self.model_params.name

    @property
    def joint_roles(self) -> tuple[str, ...]:
        return self.model_params.joint_roles

    @property
    def parameters(self) -> tuple[ParameterInfo, ...]:
        return self.model_params.parameters

    @abstractmethod
    def increments(
        self, q_start: np.ndarray, q_end: np.ndarray, params: Mapping[str, float]
    ) -> Increments:
        """Body-frame (dx, dy, dth) for steps from ``q_start`` to ``q_end`` (both (N, J))."""

    @staticmethod
    def arc(distance: np.ndarray, dth: np.ndarray) -> Increments:
        """Body-frame increment of a travel ``distance`` along the mean heading of the step."""
        half = 0.5 * dth
        return distance * np.cos(half), distance * np.sin(half), dth
