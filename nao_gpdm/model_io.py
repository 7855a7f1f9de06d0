"""Model files: one ``.npz`` holding everything a fitted :class:`~nao_gpdm.gpdm.GPDM` predicts from.

Layout: numeric arrays as ``.npy`` members plus a member ``header``, UTF-8 JSON
stored as a uint8 array. The header carries the format name and version, the
package version, the model's parameters, joint names, kernel hyper-parameters,
the reduction used (its learned state goes into ``reduction/*`` arrays),
training metadata (data source, frames, seed, optimiser, objective history) and
a SHA-256 of every array; the member ``header_sha256`` holds the SHA-256 of the
header itself (format version 2), so a truncated or tampered file - an array, a
kernel parameter, the joint order - is refused with :class:`ModelFileError` instead
of predicting garbage. Version 1 files (no header digest, written before it) still
load. Loading never unpickles.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm import __version__
from nao_gpdm.exceptions import ModelFileError
from nao_gpdm.gpdm import GPDM, FitRecord
from nao_gpdm.latent_kernels import DynamicsKernel, ReconstructionKernel
from nao_gpdm.posterior import GPDMPosterior

FORMAT_NAME = "nao_gpdm.model"
FORMAT_VERSION = 2
#: Versions this code reads: 1 (no header digest) and 2.
READABLE_VERSIONS = (1, 2)

_MODEL_ARRAYS = ("latent", "poses", "mean", "weights", "sequence_lengths", "objective_history")
_REDUCTION_PREFIX = "reduction/"
#: Arrays of the stacked correction (:meth:`StackedCorrection.to_arrays`), by this prefix.
_CORRECTION_PREFIX = "correction/"
#: A sparse model's inducing frames (rows of the latent, rows of the dynamics pairs).
_INDUCING_ARRAYS = ("reconstruction_inducing", "dynamics_inducing")


def _digest(array: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()


def _model_params(model: GPDM) -> dict[str, Any]:
    reduction = (
        model.reduction if isinstance(model.reduction, str) else type(model.reduction).__name__
    )
    return {
        "n_components": int(model.n_components),
        "reduction": reduction,
        "reduction_params": model.reduction_params,
        "balanced": bool(model.balanced),
        "n_outer": int(model.n_outer),
        "n_inner": int(model.n_inner),
        "optimizer": model.optimizer,
        "kappa": float(model.kappa),
        "noise_floor": float(model.noise_floor),
        "seed": int(model.seed),
        "dynamics_order": int(model.dynamics_order),
        "dynamics_schedule": str(model.dynamics_schedule),
        "objective_tol": model.objective_tol,
        "approximation": str(model.approximation),
        "inducing_points": int(model.inducing_points),
        "n_restarts": int(model.n_restarts),
        "gradient_tol": model.gradient_tol,
        "joint_noise_floor": None
        if model.joint_noise_floor is None
        else float(model.joint_noise_floor),
        "reconstruction_kernel": None
        if model.reconstruction_kernel is None
        else model.reconstruction_kernel.as_dict(),
        "dynamics_kernel": None
        if model.dynamics_kernel is None
        else model.dynamics_kernel.as_dict(),
    }


def _initial_kernels(params: dict[str, Any]) -> dict[str, Any]:
    """The starting kernels given to ``GPDM(...)`` (kept in the header as their values)."""
    return {
        "reconstruction_kernel": ReconstructionKernel(**params["reconstruction_kernel"])
        if params.get("reconstruction_kernel")
        else None,
        "dynamics_kernel": DynamicsKernel(**params["dynamics_kernel"])
        if params.get("dynamics_kernel")
        else None,
    }


def save_model(
    model: GPDM, path: str | os.PathLike, metadata: dict[str, Any] | None = None
) -> Path:
    """Write ``model`` to ``path`` (``.npz``); ``metadata`` is JSON-able training context."""
    model._check_fitted()
    path = Path(path)
    posterior = model.posterior_
    # "poses" holds the centred training poses (the name predates the posterior object).
    arrays: dict[str, np.ndarray] = {
        "latent": posterior.latent,
        "poses": posterior.centred_poses,
        "mean": posterior.mean,
        "weights": posterior.weights,
        "sequence_lengths": posterior.sequence_lengths.astype(np.int64),
        "objective_history": model.objective_history_,
    }
    if posterior.approximation == "sparse":
        for name in _INDUCING_ARRAYS:
            arrays[name] = np.asarray(getattr(posterior, name), dtype=np.int64)
    if model.correction_ is not None:
        for name, value in model.correction_.to_arrays().items():
            arrays[_CORRECTION_PREFIX + name] = value
    reduction_state = None
    if getattr(model, "reduction_", None) is not None and hasattr(model.reduction_, "to_dict"):
        state = model.reduction_.to_dict()
        reduction_state = state["params"]
        for name, value in state["arrays"].items():
            arrays[_REDUCTION_PREFIX + name] = np.asarray(value)
    header = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "params": _model_params(model),
        "joint_names": list(model.joint_names_) if model.joint_names_ is not None else None,
        "reconstruction_kernel": posterior.reconstruction_kernel.as_dict(),
        "dynamics_kernel": posterior.dynamics_kernel.as_dict(),
        "dynamics_weight": float(model.dynamics_weight_),
        "approximation": posterior.approximation,
        "inducing_jitter": float(posterior.inducing_jitter),
        "training": {
            "optimizer": model.optimizer_,
            "evaluations": int(model.n_evaluations_),
            "fit_time_s": float(model.fit_time_s_),
            "converged": bool(model.converged_),
            "start_objectives": [float(v) for v in model.fit_record_.start_objectives],
            "objective_history": [float(v) for v in model.objective_history_],
        },
        "reduction": reduction_state,
        "metadata": metadata or {},
        "arrays": {
            name: {"shape": list(a.shape), "dtype": str(a.dtype), "sha256": _digest(a)}
            for name, a in arrays.items()
        },
    }
    header_bytes = json.dumps(header, indent=1, allow_nan=False).encode("utf-8")
    buffer = io.BytesIO()
    digest = hashlib.sha256(header_bytes).hexdigest().encode("ascii")
    members: dict[str, Any] = {
        "header": np.frombuffer(header_bytes, dtype=np.uint8),
        "header_sha256": np.frombuffer(digest, dtype=np.uint8),
        **arrays,
    }
    np.savez(buffer, **members)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Write-then-rename so a crash mid-write never leaves a half model under the real name.
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buffer.getvalue())
    os.replace(tmp, path)
    return path


def read_header(path: str | os.PathLike) -> dict[str, Any]:
    """The JSON header of a model file (validated format name and version)."""
    with _open(path) as archive:
        return _header(archive, path)


def _open(path: str | os.PathLike):
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    try:
        return np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise ModelFileError(
            f"{path}: not a readable model file (truncated or corrupt?): {exc}"
        ) from exc


def _header(archive, path) -> dict[str, Any]:
    try:
        raw = archive["header"]
    except KeyError:
        raise ModelFileError(f"{path}: no header; not a nao_gpdm model file") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise ModelFileError(f"{path}: header unreadable (truncated or corrupt?): {exc}") from exc
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: header is not valid JSON: {exc}") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise ModelFileError(f"{path}: not a nao_gpdm model file (format {header.get('format')!r})")
    version = header.get("format_version")
    if version not in READABLE_VERSIONS:
        raise ModelFileError(
            f"{path}: model format version {version!r}; this nao_gpdm {__version__} reads "
            f"versions {', '.join(map(str, READABLE_VERSIONS))} - refit the model or use a "
            "matching nao_gpdm"
        )
    if version >= 2:
        try:
            stored = archive["header_sha256"].tobytes().decode("ascii")
        except KeyError:
            raise ModelFileError(f"{path}: the header's checksum is missing (tampered?)") from None
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, UnicodeDecodeError) as exc:
            raise ModelFileError(f"{path}: header checksum unreadable: {exc}") from exc
        if hashlib.sha256(raw.tobytes()).hexdigest() != stored:
            raise ModelFileError(f"{path}: the header does not match its checksum (tampered?)")
    return header


def load_model(path: str | os.PathLike) -> GPDM:
    """Read a model file written by :func:`save_model`; ``model.metadata_`` holds its metadata."""
    with _open(path) as archive:
        header = _header(archive, path)
        arrays: dict[str, np.ndarray] = {}
        try:
            for name, spec in header["arrays"].items():
                array = archive[name]
                if list(array.shape) != spec["shape"] or _digest(array) != spec["sha256"]:
                    raise ModelFileError(
                        f"{path}: array {name!r} does not match its checksum (tampered?)"
                    )
                arrays[name] = array
        except ModelFileError:
            raise
        except (KeyError, zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
            raise ModelFileError(
                f"{path}: array missing or unreadable (truncated or corrupt?): {exc}"
            ) from exc
    missing = [n for n in _MODEL_ARRAYS if n not in arrays]
    if missing:
        raise ModelFileError(f"{path}: arrays missing: {missing}")
    try:
        return _build(header, arrays)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: inconsistent model file: {exc}") from exc


def _build(header: dict[str, Any], arrays: dict[str, np.ndarray]) -> GPDM:
    params = dict(header["params"])
    params.update(_initial_kernels(params))
    for name, array in arrays.items():
        if not np.all(np.isfinite(array)):
            raise ValueError(f"array {name!r} contains NaN or inf")
    floor = params["noise_floor"]
    # files written before the sparse GPDM existed are exact
    approximation = header.get("approximation", "exact")
    inducing: dict[str, Any] = {}
    if approximation == "sparse":
        missing = [n for n in _INDUCING_ARRAYS if n not in arrays]
        if missing:
            raise ValueError(f"a sparse model without its inducing frames {missing}")
        inducing = {name: arrays[name].astype(np.intp) for name in _INDUCING_ARRAYS}
        inducing["inducing_jitter"] = float(header["inducing_jitter"])
    elif approximation != "exact":
        raise ValueError(f"unknown approximation {approximation!r}")
    posterior = GPDMPosterior.from_fit(
        latent=arrays["latent"],
        centred_poses=arrays["poses"],
        mean=arrays["mean"],
        weights=arrays["weights"],
        sequence_lengths=arrays["sequence_lengths"].astype(int),
        reconstruction_kernel=ReconstructionKernel(
            **header["reconstruction_kernel"], noise_floor=floor
        ),
        dynamics_kernel=DynamicsKernel(**header["dynamics_kernel"], noise_floor=floor),
        noise_floor=floor,
        # files written before second-order dynamics existed are first-order
        dynamics_order=int(params.get("dynamics_order", 1)),
        **inducing,
    )
    if posterior.n_components != params["n_components"]:
        raise ValueError("latent, poses and sequence lengths disagree in size")
    training = header["training"]
    record = FitRecord(
        objective_history=arrays["objective_history"],
        n_evaluations=int(training["evaluations"]),
        fit_time_s=float(training["fit_time_s"]),
        optimizer=training["optimizer"],
        converged=bool(training.get("converged", False)),
        start_objectives=tuple(float(v) for v in training.get("start_objectives", ())),
    )
    reduction = None
    if header.get("reduction") is not None:
        from nao_gpdm.reduction import Reduction

        reduction_arrays = {
            name[len(_REDUCTION_PREFIX) :]: a
            for name, a in arrays.items()
            if name.startswith(_REDUCTION_PREFIX)
        }
        reduction = Reduction.from_dict({"params": header["reduction"], "arrays": reduction_arrays})
    model = GPDM.from_posterior(
        posterior,
        params=params,
        joint_names=header["joint_names"],
        dynamics_weight=float(header["dynamics_weight"]),
        fit_record=record,
        reduction=reduction,
    )
    correction_arrays = {
        name[len(_CORRECTION_PREFIX) :]: a
        for name, a in arrays.items()
        if name.startswith(_CORRECTION_PREFIX)
    }
    if correction_arrays:  # files without one (older, or --correction none) predict plainly
        from nao_gpdm.correction import StackedCorrection

        model.correction_ = StackedCorrection.from_arrays(correction_arrays)
    # Where the model came from: the file's own record, not part of the fit.
    model.metadata_ = header.get("metadata", {})
    model.header_ = header
    return model
