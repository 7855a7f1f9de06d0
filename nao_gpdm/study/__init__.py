"""The paper's kernel study, measured (paper sections 5-7, METHOD.md sections 2 and 4).

For each motion, reduction (:data:`nao_gpdm.reduction.REDUCTION_NAMES`) and model
(GPDM, B-GPDM) the study fits a model with the paper's settings, scores it with
:func:`nao_gpdm.evaluation.evaluate` (latent, reconstruction, rollout, training)
and :func:`nao_gpdm.evaluation.held_out_prediction` (one- and k-step errors on
the held-out frames), and turns the paper's visual judgements into numbers. One
module per concern:

- :mod:`~nao_gpdm.study.settings`: :class:`StudySettings`, :class:`StudyMotion`
  (:func:`prepare_motion`) and the labels the report uses;
- :mod:`~nao_gpdm.study.runner`: :func:`contribution_tables` (the paper's Tables
  1 and 2, with the negative eigenvalues of indefinite kernels),
  :func:`run_configurations` (the fits, in a pool of single-threaded-BLAS
  workers, one progress line each; a configuration that raises is recorded as
  failed and the study goes on) and :func:`run_study`, which does all of it;
- :mod:`~nao_gpdm.study.claims`: :func:`summarise`, :func:`rank_configurations`
  and :func:`evaluate_claims`, a verdict (holds / does not hold, with the
  numbers) on each of the paper's :data:`CLAIMS`;
- :mod:`~nao_gpdm.study.figures` and :mod:`~nao_gpdm.study.report`: the PNG
  figures, ``results.json`` and ``report.md``.

Everything here is ROS-free; reading bags is the caller's (``nao-gpdm study``
uses :func:`nao_gpdm.datasets.load_motion`).
"""

from nao_gpdm.evaluation import PREDICTION_METHODS, held_out_prediction
from nao_gpdm.study.claims import (
    CLAIMS,
    KPCA_REDUCTIONS,
    evaluate_claims,
    rank_configurations,
    restoration_check,
    summarise,
)
from nao_gpdm.study.figures import latent_grid_columns, write_figures
from nao_gpdm.study.report import format_report, write_report_files
from nao_gpdm.study.runner import (
    ConfigurationTask,
    contribution_tables,
    run_configuration,
    run_configurations,
    run_study,
)
from nao_gpdm.study.settings import MODEL_NAMES, StudyMotion, StudySettings, prepare_motion

__all__ = [
    "CLAIMS",
    "KPCA_REDUCTIONS",
    "MODEL_NAMES",
    "PREDICTION_METHODS",
    "ConfigurationTask",
    "StudyMotion",
    "StudySettings",
    "contribution_tables",
    "evaluate_claims",
    "format_report",
    "held_out_prediction",
    "latent_grid_columns",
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
