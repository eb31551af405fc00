"""What the QP minimises: the regularisation and the potential's gradient (:mod:`.costs`)."""

from .costs import cost_matrix, potential_cost

__all__ = ["cost_matrix", "potential_cost"]
