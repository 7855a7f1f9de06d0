"""The paper's kernel study, measured (paper sections 5-7, METHOD.md sections 2 and 4).

For each motion, reduction (:data:`nao_gpdm.reduction.REDUCTION_NAMES`) and model
(GPDM, B-GPDM) the study fits a model with the paper's settings, scores it with
:func:`nao_gpdm.evaluation.evaluate` (latent, reconstruction, rollout, training)
and :func:`nao_gpdm.evaluation.held_out_prediction` (one- and k-step errors on
the held-out frames), and turns the paper's visual judgements into numbers. One
module per concern:

- :mod:`~nao_gpdm.study.settings`: :class:`StudySettings`, :class:`StudyMotion`
  (:func:`prepare_motion`), the motion kinds the claims are assigned by
  (:data:`MOTION_KINDS`, :data:`KNOWN_KINDS`) and the labels the report uses;
- :mod:`~nao_gpdm.study.paper`: the paper's Tables 1 and 2, entered once;
- :mod:`~nao_gpdm.study.runner`: :func:`contribution_tables` (the paper's Tables
  1 and 2, with the negative eigenvalues of indefinite kernels),
  :func:`run_configurations` (the fits, in a pool of single-threaded-BLAS
  workers, one progress line each; a configuration that raises is recorded as
  failed and the study goes on) and :func:`run_study`, which does all of it;
- :mod:`~nao_gpdm.study.equivalence`: which reductions start the fit from the
  same latent (linear kernel PCA is PCA; RBF-HT A is nearly tanh), measured;
- :mod:`~nao_gpdm.study.restoration`: claim 7's noise-matched reference and
  :func:`restoration_check`;
- :mod:`~nao_gpdm.study.claims`: :func:`summarise`, :func:`rank_configurations`
  and :func:`evaluate_claims`, a verdict on each of the paper's :data:`CLAIMS` at
  the paper's scope (holds / does not hold, with the numbers) and by a wider
  rule (the fraction of comparisons that hold, and those that fail);
- :mod:`~nao_gpdm.study.figures` and :mod:`~nao_gpdm.study.report`: the PNG
  figures, ``results.json`` and ``report.md``.

Everything here is ROS-free; reading bags is the caller's (``nao-gpdm study``
uses :func:`nao_gpdm.datasets.load_motion`).
"""

from nao_gpdm.evaluation import PREDICTION_METHODS, held_out_prediction
from nao_gpdm.study.claims import (
    CLAIM_SOURCES,
    CLAIMS,
    KPCA_REDUCTIONS,
    evaluate_claims,
    rank_configurations,
    summarise,
)
from nao_gpdm.study.equivalence import compare_latents, measure_equivalences
from nao_gpdm.study.figures import latent_grid_columns, write_figures
from nao_gpdm.study.report import format_report, write_report_files
from nao_gpdm.study.restoration import noise_matched_reference, restoration_check
from nao_gpdm.study.runner import (
    ConfigurationTask,
    contribution_tables,
    motion_equivalences,
    run_configuration,
    run_configurations,
    run_study,
)
from nao_gpdm.study.settings import (
    KNOWN_KINDS,
    MODEL_NAMES,
    MOTION_KINDS,
    StudyMotion,
    StudySettings,
    known_kind,
    prepare_motion,
)

__all__ = [
    "CLAIMS",
    "CLAIM_SOURCES",
    "KNOWN_KINDS",
    "KPCA_REDUCTIONS",
    "MODEL_NAMES",
    "MOTION_KINDS",
    "PREDICTION_METHODS",
    "ConfigurationTask",
    "StudyMotion",
    "StudySettings",
    "compare_latents",
    "contribution_tables",
    "evaluate_claims",
    "format_report",
    "held_out_prediction",
    "known_kind",
    "latent_grid_columns",
    "measure_equivalences",
    "motion_equivalences",
    "noise_matched_reference",
    "prepare_motion",
    "rank_configurations",
    "restoration_check",
    "run_configuration",
    "run_configurations",
    "run_study",
    "summarise",
    "write_figures",
    "write_report_files",
]
