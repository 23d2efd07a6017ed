"""Model folder checks: every broken file is named; the app never turns ready without it."""

from __future__ import annotations

import json
import re
import shutil

import pytest
from fastapi.testclient import TestClient

from hairnet.model_folder import (
    DECODER,
    ENCODER,
    FILES,
    GRAPHS,
    META,
    STRAND_DECODER,
    ModelLoadError,
    graph_prefix,
)
from service.app import create_app
from service.inference.model import HairNetModel


@pytest.fixture
def broken(dev_model_dir, tmp_path):
    """A fresh copy of the dev model to break."""
    return shutil.copytree(dev_model_dir, tmp_path / "model")


def test_good_model_loads(dev_model_dir):
    m = HairNetModel.load(dev_model_dir)
    assert m.info.feature_channels == 16 and m.info.latent_dim == 512
    assert m.scalp.mask.shape == (32, 32)


def test_large_strand_decodes_run_on_the_wide_session(dev_model_dir):
    """Calls over WIDE_CELLS cells go to the many-thread session, smaller ones stay on the
    one-thread session, and both give the same numbers."""
    import numpy as np

    from service.inference.model import WIDE_CELLS

    narrow = HairNetModel.load(dev_model_dir, intra_op_threads=1)
    m = HairNetModel.load(dev_model_dir, intra_op_threads=1, wide_threads=2)
    assert narrow.wide is None and m.wide is not None

    calls = []

    class Spy:
        def run(self, names, feeds):
            calls.append(feeds[STRAND_DECODER.input].shape)
            return wide.run(names, feeds)

    wide, m.wide[STRAND_DECODER.name] = m.wide[STRAND_DECODER.name], Spy()
    rng = np.random.default_rng(0)
    side = int(np.sqrt(WIDE_CELLS)) + 1  # just over the line
    large = rng.standard_normal((1, m.info.feature_channels, side, side), np.float32)
    small = large[:, :, :8, :8].copy()
    for features in (small, large):
        got, want = m.strand_decode(features), narrow.strand_decode(features)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert calls == [large.shape]


def test_a_batch_alone_runs_on_the_wide_sessions(dev_model_dir):
    """`alone` is True for the only batch running, False beside another; run_batch then
    picks the wide or the one-thread sessions."""
    import numpy as np

    from service.inference.strand_jobs import StrandJob, run_batch
    from service.reconstruct.density import GridCache

    m = HairNetModel.load(dev_model_dir, intra_op_threads=1, wide_threads=2)
    with m.alone() as first:
        with m.alone() as second:
            assert first and not second
    with m.alone() as again:
        assert again
    with HairNetModel.load(dev_model_dir).alone() as without_wide:
        assert not without_wide

    used = []

    class Spy:
        def __init__(self, name, session):
            self.name, self.session = name, session

        def run(self, names, feeds):
            used.append(self.name)
            return self.session.run(names, feeds)

    m.wide = {k: Spy(f"wide {k}", v) for k, v in m.wide.items()}
    m.sessions = {k: Spy(k, v) for k, v in m.sessions.items()}
    job = StrandJob(image=np.zeros((3, 256, 256), np.float32), grid=GridCache(m.bust, m.scalp)(100))
    run_batch(m, [job])
    assert used == [f"wide {g.name}" for g in GRAPHS]
    used.clear()
    with m.alone():  # another batch is running
        run_batch(m, [job])
    assert used == [g.name for g in GRAPHS]


def test_missing_folder(tmp_path):
    with pytest.raises(ModelLoadError, match=f"model folder {tmp_path / 'nope'} does not exist"):
        HairNetModel.load(tmp_path / "nope")


@pytest.mark.parametrize("name", FILES)
def test_missing_file_is_named(broken, name):
    (broken / name).unlink()
    with pytest.raises(ModelLoadError, match=f"model file {broken / name} is missing"):
        HairNetModel.load(broken)


def test_missing_int8_file_is_named(broken):
    small = graph_prefix("int8") + DECODER.file  # int8/decoder.onnx
    (broken / small).unlink()
    with pytest.raises(ModelLoadError, match=f"model file {broken / small} is missing"):
        HairNetModel.load(broken, precision="int8")


def test_corrupt_file_fails_its_hash(broken):
    path = broken / STRAND_DECODER.file
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelLoadError, match=f"model file {path} is corrupt: sha256"):
        HairNetModel.load(broken)


def test_corrupt_file_without_hash_fails_to_load(broken):
    meta = json.loads((broken / META).read_text())
    del meta["files"]
    (broken / META).write_text(json.dumps(meta))
    (broken / ENCODER.file).write_bytes(b"this is not an onnx file")
    with pytest.raises(ModelLoadError, match=f"model file {broken / ENCODER.file} could not"):
        HairNetModel.load(broken)


def test_swapped_graphs_are_caught(broken):
    meta = json.loads((broken / META).read_text())
    del meta["files"]
    (broken / META).write_text(json.dumps(meta))
    shutil.copyfile(broken / DECODER.file, broken / ENCODER.file)
    # the decoder's inputs where the encoder's belong
    with pytest.raises(ModelLoadError, match=re.escape(f"has inputs {DECODER.inputs} and outputs")):
        HairNetModel.load(broken)


def test_bad_model_json(broken):
    (broken / META).write_text("{not json")
    with pytest.raises(ModelLoadError, match=f"model file {broken / META} is not valid JSON"):
        HairNetModel.load(broken)


def test_app_does_not_start_without_its_model(make_settings, broken, caplog):
    (broken / DECODER.file).unlink()
    app = create_app(make_settings(model_dir=broken))
    with pytest.raises(ModelLoadError, match=f"model file {broken / DECODER.file} is missing"):
        with TestClient(app):
            pass
    assert app.state.runtime is None  # never ready
    assert any("cannot start: model file" in r.getMessage() for r in caplog.records)
