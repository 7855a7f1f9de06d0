"""Model files: round trip, and every way a file can be bad."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from nao_gpdm.gpdm import GPDM
from nao_gpdm.model_io import FORMAT_VERSION, ModelFileError, load_model, read_header, save_model


@pytest.fixture(scope="module")
def model() -> tuple[GPDM, np.ndarray]:
    t = np.linspace(0, 6 * np.pi, 60)
    rng = np.random.default_rng(0)
    poses = np.c_[np.sin(t), np.cos(t), np.sin(2 * t), 0.5 * np.cos(t) ** 2] + 0.01 * rng.normal(
        size=(60, 4)
    )
    names = ("HeadYaw", "HeadPitch", "LKneePitch", "RKneePitch")
    return GPDM(reduction="rbf_ht_b", n_outer=3, n_inner=5).fit(poses, names), poses


def test_round_trip_gives_identical_predictions(model, tmp_path):
    fitted, poses = model
    path = save_model(fitted, tmp_path / "m.npz", metadata={"source": "unit test", "frames": 60})
    loaded = load_model(path)
    assert loaded.joint_names_ == fitted.joint_names_
    assert loaded.metadata_ == {"source": "unit test", "frames": 60}
    x = np.array([[0.1, 0.2, -0.3], [1.0, 0.0, 0.5]])
    for a, b in zip(loaded.predict_next_latent(x), fitted.predict_next_latent(x)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(loaded.latent_to_pose(x), fitted.latent_to_pose(x))
    np.testing.assert_array_equal(loaded.predict_next(poses[:20]), fitted.predict_next(poses[:20]))
    np.testing.assert_array_equal(loaded.rollout(x[0], 10), fitted.rollout(x[0], 10))
    # The reduction's learned state comes back too and projects identically.
    np.testing.assert_allclose(
        loaded.reduction_.transform(poses), fitted.reduction_.transform(poses)
    )
    header = read_header(path)
    assert header["format_version"] == FORMAT_VERSION
    assert header["params"]["reduction"] == "rbf_ht_b"
    assert header["training"]["objective_history"] == list(fitted.objective_history_)
    # No pickle anywhere: numpy refuses object arrays with allow_pickle=False.
    with np.load(path, allow_pickle=False) as archive:
        assert all(archive[k].dtype != object for k in archive.files)


def test_a_restarted_fit_keeps_its_starts_objectives(model, tmp_path):
    _fitted, poses = model
    restarted = GPDM(reduction="pca", n_outer=2, n_inner=3, n_restarts=1).fit(poses)
    loaded = load_model(save_model(restarted, tmp_path / "restarted.npz"))
    assert loaded.n_restarts == 1
    starts = loaded.fit_record_.start_objectives
    assert len(starts) == 2 and starts == restarted.fit_record_.start_objectives
    assert min(starts) == loaded.objective_history_[-1]


def _rewrite(src, dst, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, edit(item.filename, zin.read(item.filename)))


def _edit_header(path, tmp_path, change):
    def edit(name, data):
        if name != "header.npy":
            return data
        arr = np.load(__import__("io").BytesIO(data))
        header = json.loads(arr.tobytes())
        change(header)
        buf = __import__("io").BytesIO()
        np.save(buf, np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
        return buf.getvalue()

    out = tmp_path / "edited.npz"
    _rewrite(path, out, edit)
    return out


def test_bad_files_give_model_file_error(model, tmp_path):
    fitted, _ = model
    path = save_model(fitted, tmp_path / "m.npz")
    data = path.read_bytes()

    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "missing.npz")
    for cut in (10, len(data) // 3, len(data) - 30):
        truncated = tmp_path / f"cut{cut}.npz"
        truncated.write_bytes(data[:cut])
        with pytest.raises(ModelFileError):
            load_model(truncated)
    (tmp_path / "junk.npz").write_bytes(b"not a model at all" * 10)
    with pytest.raises(ModelFileError, match="not a readable model file"):
        load_model(tmp_path / "junk.npz")

    with pytest.raises(ModelFileError, match="format version 99"):
        load_model(_edit_header(path, tmp_path, lambda h: h.update(format_version=99)))
    with pytest.raises(ModelFileError, match="not a nao_gpdm model"):
        load_model(_edit_header(path, tmp_path, lambda h: h.update(format="other")))

    def tamper(name, payload):
        if name == "latent.npy":
            payload = bytearray(payload)
            payload[-3] ^= 0x5A
            return bytes(payload)
        return payload

    _rewrite(path, tmp_path / "tampered.npz", tamper)
    with pytest.raises(ModelFileError, match="checksum"):
        load_model(tmp_path / "tampered.npz")

    _rewrite(path, tmp_path / "noarr.npz", lambda n, d: d)
    with zipfile.ZipFile(tmp_path / "noarr.npz") as z:
        names = z.namelist()
    assert "weights.npy" in names
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(tmp_path / "drop.npz", "w") as zout:
        for item in zin.infolist():
            if item.filename != "weights.npy":
                zout.writestr(item, zin.read(item.filename))
    with pytest.raises(ModelFileError, match="missing"):
        load_model(tmp_path / "drop.npz")


def test_unfitted_model_cannot_be_saved(tmp_path):
    from nao_gpdm.exceptions import NotFittedError

    with pytest.raises(NotFittedError):
        save_model(GPDM(), tmp_path / "m.npz")
    assert not (tmp_path / "m.npz").exists()


def test_a_second_order_model_round_trips(tmp_path, tiny_walk):
    from nao_gpdm.gpdm import GPDM

    model = GPDM(reduction="pca", n_outer=2, n_inner=3, dynamics_order=2).fit(tiny_walk[:80])
    loaded = load_model(save_model(model, tmp_path / "order2.npz"))
    assert loaded.dynamics_order == 2 and loaded.posterior_.dynamics_order == 2
    start = model.latent_[10:12]
    np.testing.assert_array_equal(loaded.rollout(start, 10), model.rollout(start, 10))
    np.testing.assert_array_equal(
        loaded.predict_ahead(tiny_walk[100:140], 3), model.predict_ahead(tiny_walk[100:140], 3)
    )


def test_a_file_of_the_previous_layout_loads(tmp_path, tiny_model_path):
    """Version 1 files (written before this session's changes) have no header digest
    and no ``dynamics_order``, ``joint_noise_floor``, ``reconstruction_kernel`` or
    ``dynamics_kernel`` parameters."""
    with np.load(tiny_model_path, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files if name != "header_sha256"}
    header = json.loads(members["header"].tobytes().decode("utf-8"))
    header["format_version"] = 1
    for key in (
        "dynamics_order",
        "joint_noise_floor",
        "reconstruction_kernel",
        "dynamics_kernel",
        "n_restarts",
    ):
        del header["params"][key]
    del header["training"]["start_objectives"]
    members["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    old = tmp_path / "old.npz"
    np.savez(old, **members)
    loaded, current = load_model(old), load_model(tiny_model_path)
    assert loaded.dynamics_order == 1
    assert (loaded.n_restarts, loaded.fit_record_.start_objectives) == (0, ())
    poses = current.reconstruct()[:30]
    np.testing.assert_array_equal(loaded.predict_ahead(poses, 2), current.predict_ahead(poses, 2))


def test_a_version_2_file_without_its_header_digest_is_refused(tmp_path, tiny_model_path):
    with np.load(tiny_model_path, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files if name != "header_sha256"}
    np.savez(tmp_path / "stripped.npz", **members)
    with pytest.raises(ModelFileError, match="checksum is missing"):
        load_model(tmp_path / "stripped.npz")
