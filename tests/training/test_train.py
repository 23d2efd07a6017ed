"""Training, resume, export and evaluation end to end on tiny shards (smoke config)."""

import json

import numpy as np
import pytest
import torch

from hairnet.checksum import sha256
from hairnet.model_folder import (
    ENCODER,
    GEOMETRY,
    GRAPH_FILES,
    IMAGE_SHAPE,
    META,
    SMALL,
    STRAND_DECODER,
    output_shapes,
)
from hairnet.onnx_session import onnx_session
from training.export import export
from training.losses import HairLoss
from training.model import HairNet
from training.train import learning_rate, parse_args, train

FAST = ["--max_steps", "6", "--eval_interval", "3", "--ckpt_interval", "3", "--batch_size", "2",
        "--eval_samples", "4"]  # fmt: skip


def config(shards, out, *extra):
    return parse_args(["--config", "configs/smoke.json", "--data_dir", str(shards),
                       "--out-dir", str(out), *FAST, *extra])  # fmt: skip


@pytest.fixture(scope="module")
def run(shards, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "a"
    summary = train(*config(shards, out))
    return out, summary


def test_unknown_key_refused():
    with pytest.raises(SystemExit, match="unknown config key --learning_rate"):
        parse_args(["--learning_rate", "1"])


def test_overrides_are_typed():
    cfg, resume, overrides = parse_args(["--config", "configs/smoke.json", "--bf16", "--lr=0.5",
                                         "--max-minutes", "2", "--resume"])  # fmt: skip
    assert cfg.bf16 is True and cfg.lr == 0.5 and cfg.max_minutes == 2.0 and resume
    assert cfg.image_size == 64  # from the file
    assert set(overrides) == {"bf16", "lr", "max_minutes"}


def test_loss_goes_down(shards):
    """A few Adam steps on one fixed batch lower the loss."""
    torch.manual_seed(0)
    cfg, _, _ = config(shards, "unused")
    torch.set_num_threads(cfg.num_threads)
    from training.data import ShardDataset, image_to_float

    data = ShardDataset(shards, "train", cfg.val_fraction)
    b = torch.utils.data.default_collate([data[i] for i in range(2)])
    model, loss = HairNet(cfg.model_config()), HairLoss()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(10):
        p, c = model(image_to_float(b["image"]))
        terms = loss(p, c, b["offsets"], b["curvatures"], b["visibility"])
        opt.zero_grad()
        terms["loss"].backward()
        opt.step()
        losses.append(terms["loss"].item())
    assert losses[-1] < 0.5 * losses[0], losses


def test_run_writes_log_and_checkpoints(run):
    out, summary = run
    assert summary["step"] == 6 and summary["reason"] == "max_steps"
    lines = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    kinds = [x["kind"] for x in lines]
    assert kinds.count("train") == 6 and kinds.count("val") == 2 and kinds[-1] == "end"
    assert all(np.isfinite(x["loss"]) for x in lines if x["kind"] == "train")
    assert lines[-1]["val"]["pos_err"] > 0  # metres on held-out hairstyles
    ckpt = torch.load(out / "ckpt-latest.pt", weights_only=False)
    assert ckpt["step"] == 6 and ckpt["config"]["image_size"] == 64
    assert (out / "ckpt-best.pt").exists()


def test_resume_continues_exactly(run, shards, tmp_path):
    out, _ = run
    half = train(*config(shards, tmp_path, "--max_steps", "3"))
    assert half["step"] == 3
    cfg, resume, overrides = config(shards, tmp_path, "--resume")
    assert resume
    assert train(cfg, resume, overrides)["step"] == 6
    a = torch.load(out / "ckpt-latest.pt", weights_only=False)
    b = torch.load(tmp_path / "ckpt-latest.pt", weights_only=False)
    for k, v in a["model"].items():
        torch.testing.assert_close(b["model"][k], v, rtol=0, atol=1e-6, msg=k)
    assert a["optimizer"]["state"][0]["step"] == b["optimizer"]["state"][0]["step"]


def test_resume_cannot_change_the_network(run, shards):
    out, _ = run
    with pytest.raises(SystemExit, match="width is fixed by the checkpoint"):
        train(*config(shards, out, "--resume", "--width", "0.25"))


def test_cosine_follows_the_time_budget():
    """With max_minutes the rate anneals by the clock too: a slow chunk ends at min_lr."""
    cfg = parse_args(["--config", "configs/smoke.json", "--lr_schedule", "cosine",
                      "--max_steps", "1000", "--warmup_steps", "0",
                      "--max_minutes", "10"])[0]  # fmt: skip
    assert learning_rate(cfg, 10, 0.0) > 0.99 * cfg.lr  # early by both measures
    assert learning_rate(cfg, 10, 5.0) == pytest.approx(0.5 * (cfg.lr + cfg.min_lr))
    assert learning_rate(cfg, 10, 10.0) == pytest.approx(cfg.min_lr)
    assert learning_rate(cfg, 1000, 0.0) == pytest.approx(cfg.min_lr)  # steps still count


def test_time_budget_ends_with_checkpoint(shards, tmp_path):
    summary = train(*config(shards, tmp_path, "--max_steps", "1000", "--max_minutes", "0.0001"))
    assert summary["reason"] == "time budget" and summary["step"] < 1000
    assert torch.load(tmp_path / "ckpt-latest.pt", weights_only=False)["step"] == summary["step"]


@pytest.fixture(scope="module")
def exported(run, shards, tmp_path_factory):
    out, _ = run
    folder = tmp_path_factory.mktemp("models") / "smoke"
    info = export(out / "ckpt-latest.pt", folder, calib_data=str(shards), calib_samples=8,
                  dynamo=False)  # fmt: skip
    return folder, info


def test_export_folder(exported):
    folder, info = exported
    for f in (*GRAPH_FILES, *GEOMETRY):
        assert (folder / f).exists()
        assert info["files"][f] == sha256(folder / f)
    for f in GRAPH_FILES:
        assert (folder / SMALL / f).exists()
    saved = json.loads((folder / META).read_text())
    assert saved["feature_channels"] == 16 and saved["training"]["step"] == 6
    assert max(saved["parity_fp32_max_abs"].values()) <= 1e-4
    assert saved["small_variant"]["kind"].startswith("int8-qdq")
    assert saved["small_variant"]["point_distance_mean_m"] < 0.05


def strand_decode_shapes(folder, n: int, h: int, w: int, info: dict) -> tuple[list, list]:
    """The shapes of the strand decoder's outputs in `folder` for n random h × w features,
    and the ones the contract (model_folder.output_shapes) says they must have."""
    channels = info["feature_channels"]
    sd = onnx_session(folder / STRAND_DECODER.file)
    features = np.random.rand(n, channels, h, w).astype(np.float32)
    got = sd.run(list(STRAND_DECODER.outputs), {STRAND_DECODER.input: features})
    want = output_shapes(n, info["z_dim"], channels, h, w)
    return [o.shape for o in got], [want[name] for name in STRAND_DECODER.outputs]


def test_onnx_dynamic_shapes(exported):
    folder, info = exported
    got, want = strand_decode_shapes(folder, 3, 48, 48, info)
    assert got == want
    got, want = strand_decode_shapes(folder, 1, 2, 3, info)  # the service's load-time H, W
    assert got == want
    enc = onnx_session(folder / ENCODER.file)
    image = np.random.rand(5, *IMAGE_SHAPE).astype(np.float32)
    (z,) = enc.run(list(ENCODER.outputs), {ENCODER.input: image})
    assert z.shape == (5, info["z_dim"]) == (5, 32)  # the smoke config's latent


def test_export_default_exporter(run, tmp_path):
    """The exporter `make export` and `python -m training.export` use (torch.export, the
    dynamo path; the other tests take the faster TorchScript one), with the fp16 small
    variant it writes when no calibration data is given; both precisions decode with
    dynamic N, H, W."""
    out, _ = run
    info = export(out / "ckpt-latest.pt", tmp_path / "m")
    assert max(info["parity_fp32_max_abs"].values()) <= 1e-4
    assert info["small_variant"]["kind"] == "fp16"
    for folder in (tmp_path / "m", tmp_path / "m" / SMALL):
        for n, h, w in ((2, 2, 3), (1, 48, 48)):
            got, want = strand_decode_shapes(folder, n, h, w, info)
            assert got == want, (folder, n, h, w)


def test_init_from_an_exported_model_round_trips_its_weights(run, exported):
    from training.onnx_weights import from_model_folder

    out, _ = run
    folder, _ = exported
    trained = HairNet.from_checkpoint(out / "ckpt-latest.pt")
    loaded = from_model_folder(folder)
    own = trained.state_dict()
    assert set(loaded.state_dict()) == set(own)
    for k, v in loaded.state_dict().items():
        torch.testing.assert_close(v, own[k], rtol=0, atol=1e-6, msg=k)


def test_init_starts_training_from_the_shipped_weights(exported, shards, tmp_path):
    folder, _ = exported
    cfg, resume, overrides = config(shards, tmp_path, "--init", str(folder), "--max_steps", "1",
                                    "--lr", "1e-12", "--warmup_steps", "0")  # fmt: skip
    train(cfg, resume, overrides)
    from training.onnx_weights import from_model_folder

    start = from_model_folder(folder).state_dict()
    after = torch.load(tmp_path / "ckpt-latest.pt", weights_only=False)["model"]
    for k, v in start.items():  # one step at a vanishing lr: still the shipped weights
        torch.testing.assert_close(after[k], v, rtol=0, atol=1e-5, msg=k)
    # the export records where the run started: the chunk behind the init model, and totals
    before = json.loads((folder / META).read_text())["training"]
    info = export(tmp_path / "ckpt-latest.pt", tmp_path / "next", dynamo=False)
    (chunk,) = info["lineage"]
    assert chunk["step"] == before["step"] and chunk["images_seen"] == before["images_seen"]
    assert info["training"]["total_images_seen"] == before["images_seen"] + 2


def test_init_refuses_another_network(exported, shards, tmp_path):
    folder, _ = exported
    for other in (("--z_dim", "16"), ("--image_size", "32"), ("--feature_channels", "8")):
        with pytest.raises(SystemExit, match="its network is"):
            train(*config(shards, tmp_path, "--init", str(folder), *other))


def test_init_into_a_wider_network_starts_from_the_same_function(exported, shards, tmp_path):
    """`--init` with more channels than the shipped network (training.widen): the wider
    network has the new shapes and, one step at a vanishing rate later, still gives the
    shipped network's strands."""
    from training.onnx_weights import from_model_folder

    folder, _ = exported
    cfg, resume, overrides = config(shards, tmp_path, "--init", str(folder), "--max_steps", "1",
                                    "--lr", "1e-12", "--warmup_steps", "0", "--width", "0.25",
                                    "--feature_channels", "24")  # fmt: skip
    train(cfg, resume, overrides)
    small = from_model_folder(folder)
    wide = HairNet.from_checkpoint(tmp_path / "ckpt-latest.pt").eval()
    assert wide.num_params() > small.num_params()
    assert wide.decoder.conv3.weight.shape[0] == 24
    image = torch.rand(2, *IMAGE_SHAPE)
    with torch.no_grad():
        for got, want in zip(wide(image), small(image), strict=True):
            torch.testing.assert_close(got, want, rtol=0, atol=1e-4)


def test_evaluate_table(run, exported, shards, test_shards, tmp_path):
    from training.evaluate import evaluate, markdown

    out, _ = run
    folder, _ = exported
    result = evaluate({"HairNet": str(folder), "checkpoint": str(out / "ckpt-latest.pt")},
                      str(test_shards), train_dir=str(shards))  # fmt: skip
    rows = result["rows"]
    assert set(rows) == {
        "HairNet", "checkpoint", "nearest neighbour", "average hairstyle", "ground truth"
    }  # fmt: skip
    assert rows["HairNet"]["samples"] == 6
    for k in ("pos_visible_mean_m", "pos_invisible_mse_m2", "curvature_mse_m2", "collision"):
        assert np.isfinite(rows["HairNet"][k])
    # ONNX and PyTorch give the same table
    assert (
        abs(rows["HairNet"]["pos_visible_mean_m"] - rows["checkpoint"]["pos_visible_mean_m"]) < 1e-5
    )
    assert rows["nearest neighbour"]["pos_visible_mean_m"] > 0
    assert "| nearest neighbour |" in markdown(result)
    # per class: the samples of every class add up to the whole test set
    assert sum(c["HairNet"]["samples"] for c in result["classes"].values()) == 6
    # per hairstyle: the samples' hairstyles, a share in [0, 1] that beat the average
    per_hair = result["per_hairstyle_mean_m"]
    assert set(per_hair["HairNet"]) == set(per_hair["average hairstyle"])
    assert set(result["beats_average"]) == {"HairNet", "checkpoint", "nearest neighbour"}
    assert "beats the average hairstyle" in markdown(result)


def test_evaluate_mirror_averaged_row(exported, test_shards):
    """`--mirror-average`: a row for the model's answers mirror-averaged. A mirror-symmetric
    input then gets a mirror-symmetric answer, which the plain network's is not."""
    from hairnet import orientation
    from hairnet.strands import mirror_maps
    from training.data import ShardDataset
    from training.evaluate import Predictor, evaluate

    folder, _ = exported
    rows = evaluate({"HairNet": str(folder)}, str(test_shards), mirror_average=True)["rows"]
    assert list(rows) == ["HairNet", "HairNet, mirror-averaged", "ground truth"]
    assert rows["HairNet, mirror-averaged"]["samples"] == rows["HairNet"]["samples"]
    image = ShardDataset(str(test_shards), "all")[0]["image"].numpy().astype(np.float32) / 255
    sym = image.copy()
    sym[:, :, 128:] = orientation.mirror(image)[:, :, 128:]  # the right half: the left's mirror
    np.testing.assert_allclose(orientation.mirror(sym), sym, atol=1e-6)
    predict = Predictor(folder)
    plain = predict(sym[None])
    averaged = predict.mirror_averaged(sym[None])
    np.testing.assert_allclose(mirror_maps(*averaged)[0], averaged[0], atol=1e-5)
    assert not np.allclose(mirror_maps(*plain)[0], plain[0], atol=1e-4)


def test_fit_metrics_both_ways(exported, test_shards):
    """training.fit_eval: the service's answer with and without fitting, on test shards."""
    from training.fit_eval import fit_markdown, fit_metrics

    folder, _ = exported
    r = fit_metrics(str(folder), str(test_shards), max_samples=4)
    assert r["samples"] == 4 and r["fit_ms"] > 0
    for mode in ("off", "on"):
        assert 0.0 <= r[mode]["iou"] <= 1.0
        deg = r[mode]["orientation_deg"]  # NaN where no pixel is covered by both
        assert np.isnan(deg) or 0.0 <= deg <= 90.0
        assert r[mode]["visible_m"] > 0 and r[mode]["invisible_m"] > 0
    # the fitting did something to the answers it was given
    assert r["per_sample"]["on"]["visible_m"] != r["per_sample"]["off"]["visible_m"]
    assert "| silhouette IoU |" in fit_markdown(r)
    # fitted in the view the service estimates: the network reads the upload's image (the
    # label snapped to its three values, within 8-bit rounding of the render), so the
    # unfitted answers are nearly the same; the fitted ones move with the view
    e = fit_metrics(str(folder), str(test_shards), max_samples=4, estimated_view=True)
    for metric, values in r["per_sample"]["off"].items():
        np.testing.assert_allclose(e["per_sample"]["off"][metric], values, rtol=1e-3)
    assert e["per_sample"]["on"]["visible_m"] != r["per_sample"]["on"]["visible_m"]


def test_average_hairstyle_is_the_mean_training_offsets(shards):
    from training.data import ShardDataset
    from training.evaluate import AverageHairstyle

    train = ShardDataset(shards, "train")
    avg = AverageHairstyle(shards)
    assert avg.count == train.n_hairstyles
    want = train.offsets.astype(np.float64).mean(0)  # (100, 3, 32, 32)
    np.testing.assert_allclose(avg.offsets.numpy(), want, atol=1e-6)
    o, c = avg.strands(3)
    assert o.shape == (3, 100, 3, 32, 32) and c.shape == (3, 100, 32, 32)


def test_beats_counts_hairstyles_below_the_baseline():
    from training.evaluate import beats

    per_hair = {"m": {1: 0.1, 2: 0.3, 3: 0.2}, "avg": {1: 0.2, 2: 0.2, 3: 0.25}}
    assert beats(per_hair, "avg") == {"m": 2 / 3}
    assert beats(per_hair, "missing") == {}


def test_ema_is_validated_kept_and_resumed(shards, tmp_path):
    """With ema_decay the average differs from the raw weights it follows, ckpt-best holds
    the better of the two by validation, and a resumed run ends with the same average as a
    straight one."""
    straight = train(*config(shards, tmp_path / "a", "--ema_decay", "0.5"))
    latest = torch.load(tmp_path / "a" / "ckpt-latest.pt", weights_only=False)
    best = torch.load(tmp_path / "a" / "ckpt-best.pt", weights_only=False)
    raw, avg = latest["model"], latest["ema"]
    name = next(k for k in raw if k.endswith("weight"))
    assert not torch.equal(raw[name], avg[f"module.{name}"])  # averaged, not the raw weights
    assert best["step"] in (3, 6)
    vals = [json.loads(x) for x in (tmp_path / "a" / "log.jsonl").read_text().splitlines()]
    vals = [x for x in vals if x["kind"] == "val"]
    assert all(x["raw_pos_err"] > 0 for x in vals)
    assert best["best_val"] == min(min(x["pos_err"], x["raw_pos_err"]) for x in vals)
    at_best = next(x for x in vals if x["step"] == best["step"])
    if best["kept"] == "average":
        assert at_best["pos_err"] <= at_best["raw_pos_err"]
        torch.testing.assert_close(best["model"][name], best["ema"][f"module.{name}"])
    else:
        assert best["kept"] == "raw" and at_best["raw_pos_err"] < at_best["pos_err"]
        assert not torch.equal(best["model"][name], best["ema"][f"module.{name}"])
    train(*config(shards, tmp_path / "b", "--ema_decay", "0.5", "--max_steps", "3"))
    cfg, resume, overrides = config(shards, tmp_path / "b", "--resume")
    assert train(cfg, resume, overrides)["step"] == straight["step"]
    resumed = torch.load(tmp_path / "b" / "ckpt-latest.pt", weights_only=False)["ema"]
    for k, v in avg.items():
        torch.testing.assert_close(resumed[k], v, rtol=0, atol=1e-6, msg=k)


def test_fit_metrics_mirror_averaged(exported, test_shards):
    """fit_eval with `mirror_average`: the answers the service gives by default, not the
    plain network's, with and without fitting, at 32×32 and at a client's density."""
    from training.fit_eval import fit_metrics

    folder, _ = exported
    plain = fit_metrics(str(folder), str(test_shards), max_samples=2, strands=3000)
    mirrored = fit_metrics(str(folder), str(test_shards), max_samples=2, strands=3000,
                           mirror_average=True)  # fmt: skip
    for mode in ("off", "on"):
        for metric in ("visible_m", "iou"):
            assert mirrored["per_sample"][mode][metric] != plain["per_sample"][mode][metric]


def test_answer_montage_picks_each_class_median():
    from training.answer_montage import median_hairstyles

    error = np.array([3.0, 0.5, 1.0, 2.0, 9.0, 4.0])
    classes = np.array([2, 7, 2, 2, 7, 0])
    # class 2: errors 3, 1, 2 → the median 2 is hairstyle 3; class 7: 0.5, 9 → the upper, 4
    assert median_hairstyles(error, classes) == {0: 5, 2: 3, 7: 4}


def test_answer_montage_draws_a_row_per_class(exported, test_shards, tmp_path):
    import cv2

    from training.answer_montage import TILE, main, montage
    from training.data import ShardDataset

    folder, _ = exported
    classes = np.unique(ShardDataset(test_shards, split="all").classes)
    img = montage(str(folder), str(test_shards))
    assert img.shape == (32 + len(classes) * TILE, 7 * TILE, 3)
    truth, answer = img[32 : 32 + TILE, TILE : 4 * TILE], img[32 : 32 + TILE, 4 * TILE :]
    assert np.abs(truth.astype(int) - answer.astype(int)).mean() > 1  # not the same strands
    out = tmp_path / "answers.png"
    assert main([str(folder), str(test_shards), "--out", str(out)]) == 0
    assert cv2.imread(str(out)).shape == (16 + len(classes) * TILE // 2, 7 * TILE // 2, 3)
