"""Online latent filtering for a fitted GPDM (ROS-free): the predictor node's core.

* :class:`LatentFilter` (:mod:`nao_gpdm.online.filter`): pose in, latent and
  predicted poses out, one message at a time;
* :class:`FastPosterior` (:mod:`nao_gpdm.online.fast`): the arrays that make one
  evaluation of the inference objective cheap, and its trust-region Newton solver
  (the small dense algebra in :mod:`nao_gpdm.online._trust_region`).
"""

from nao_gpdm.online.fast import FastPosterior
from nao_gpdm.online.filter import PRIORS, SOLVERS, FilterStep, LatentFilter

__all__ = ["PRIORS", "SOLVERS", "FastPosterior", "FilterStep", "LatentFilter"]
